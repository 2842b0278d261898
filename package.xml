<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hasel_ros</name>
  <version>0.1.0</version>
  <description>
    Peano-HASEL electrohydraulic soft actuators on ROS 2: the dynamic model of
    Rothemund et al. (PNAS 2020) as a simulated plant, voltage command and
    closed-loop control, and an observer of strain, regime, rise and fall times.
  </description>
  <maintainer email="maintainers@users.noreply.haselros.example">hasel_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <!-- the progress bar of sweep and identify campaigns -->
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- setup.py's extra 'distributed' (sweep and identify with scheduler, doc/distributed.md):
       optional to run, tested on a local cluster -->
  <test_depend>python3-dask</test_depend>
  <test_depend>python3-distributed</test_depend>
  <test_depend>ament_index_python</test_depend>
  <test_depend>launch_testing</test_depend>
  <test_depend>ros2bag</test_depend>
  <test_depend>rosbag2_storage_mcap</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
