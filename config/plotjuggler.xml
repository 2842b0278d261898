<?xml version='1.0' encoding='UTF-8'?>
<!-- PlotJuggler 3.x layout for one hasel_ros actuator in the root namespace, joint hasel
     (doc/plotjuggler.md). SI units: m, m/s, V, dimensionless strain, s. -->
<root>
 <tabbed_widget name="Main Window" parent="main_window">
  <Tab containers="1" tab_name="hasel">
   <Container>
    <DockSplitter orientation="-" count="5" sizes="0.2;0.2;0.2;0.2;0.2">
     <DockArea name="stroke x (m)">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="10.000000" bottom="0.000000" top="0.005000"/>
       <limitY/>
       <curve name="/joint_states/hasel/position" color="#1f77b4"/>
      </plot>
     </DockArea>
     <DockArea name="velocity dx/dt (m/s)">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="10.000000" bottom="-0.200000" top="0.200000"/>
       <limitY/>
       <curve name="/joint_states/hasel/velocity" color="#ff7f0e"/>
      </plot>
     </DockArea>
     <DockArea name="applied voltage (V)">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="10.000000" bottom="-6500.000000" top="6500.000000"/>
       <limitY/>
       <curve name="/joint_states/hasel/effort" color="#d62728"/>
      </plot>
     </DockArea>
     <DockArea name="strain (-)">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="Lines">
       <range left="0.000000" right="10.000000" bottom="0.000000" top="0.120000"/>
       <limitY/>
       <curve name="/strain/data" color="#2ca02c"/>
      </plot>
     </DockArea>
     <DockArea name="rise and fall times (s)">
      <plot mode="TimeSeries" flip_x="false" flip_y="false" style="LinesAndDots">
       <range left="0.000000" right="10.000000" bottom="0.000000" top="1.000000"/>
       <limitY/>
       <curve name="/rise_time/data" color="#9467bd"/>
       <curve name="/fall_time/data" color="#8c564b"/>
      </plot>
     </DockArea>
    </DockSplitter>
   </Container>
  </Tab>
  <currentTabIndex index="0"/>
 </tabbed_widget>
 <use_relative_time_offset enabled="1"/>
 <Plugins>
  <plugin ID="ROS2 Topic Subscriber">
   <use_header_stamp value="false"/>
   <discard_large_arrays value="true"/>
   <max_array_size value="100"/>
   <boolean_strings_to_number value="true"/>
   <remove_suffix_from_strings value="true"/>
   <selected_topics value="/joint_states;/strain;/rise_time;/fall_time"/>
  </plugin>
 </Plugins>
 <previouslyLoaded_Datafiles/>
 <previouslyLoaded_Streamer name="ROS2 Topic Subscriber"/>
 <customMathEquations/>
 <snippets/>
</root>
