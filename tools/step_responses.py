# Copyright 2026 The hasel_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Closed-loop step responses over topics: plant, observer and command (bringup).

    python tools/step_responses.py

For each Fig. 3 actuator and strain setpoints of 1 %, 3 % and 5 %, runs
bringup on real time with the plant's controller (control_mode strain, the
preset's gains, doc/control_results.md) and the command node in closed
loop, which sends it the setpoint that this tool publishes on
``strain_setpoint`` once it hears the nodes, and measures, on the
observer's ``strain`` topic: the rise time (from the first sample with a
non-zero applied voltage, joint_states effort, to the first strain >= 0.9
setpoint), the overshoot (peak / setpoint - 1) and the steady-state error
(largest |strain - setpoint| over the last second).  Needs the
environment of tools/env.sh (source it first).
"""

import subprocess
import sys
import time

import numpy as np
import rclpy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

BIN = 'install/hasel_ros/lib/hasel_ros/bringup'
SECONDS = {'fig3_viscous': 4.0, 'fig3_inertial': 2.0}
"""Per preset: run time, s."""


def step_response(node, preset, setpoint):
    """Return (rise time s, overshoot, steady-state error) of one closed-loop step."""
    seconds = SECONDS[preset]
    strain, commands = [], []
    node.create_subscription(Float64, 'strain',
                             lambda m: strain.append((time.monotonic(), m.data)), 1000)
    node.create_subscription(JointState, 'joint_states',
                             lambda m: commands.append((time.monotonic(), m.effort[0])), 1000)
    setpoints = node.create_publisher(Float64, 'strain_setpoint', 10)
    process = subprocess.Popen(
        [BIN, '--preset', preset, '--ros-args', '-p', 'mode:=closed_loop',
         '-p', 'control_mode:=strain', '-p', 'strain_setpoint:=0.0'],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        # Step only once this node hears the strain and the commands.
        while not (len(strain) > 200 and commands and setpoints.get_subscription_count()):
            rclpy.spin_once(node, timeout_sec=0.05)
        strain.clear()
        commands.clear()
        setpoints.publish(Float64(data=setpoint))
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        process.send_signal(subprocess.signal.SIGINT)
        process.wait(timeout=20)
    start = next(t for t, v in commands if v != 0.0)
    times = np.array([t for t, _ in strain]) - start
    values = np.array([v for _, v in strain])
    reached = np.flatnonzero((times >= 0) & (values >= 0.9 * setpoint))
    rise = times[reached[0]] if reached.size else float('nan')
    last = values[times > times[-1] - 1.0]
    return rise, values.max() / setpoint - 1.0, np.abs(last - setpoint).max()


def main():
    """Measure and print the six step responses."""
    rclpy.init()
    print(f'{"actuator":15s} {"setpoint":>8s} {"t_R (ms)":>9s} {"overshoot":>9s} '
          f'{"steady error":>13s}')
    for preset in SECONDS:
        for setpoint in (0.01, 0.03, 0.05):
            node = rclpy.create_node('step_response')
            rise, overshoot, error = step_response(node, preset, setpoint)
            node.destroy_node()
            print(f'{preset:15s} {setpoint * 100:7.0f}% {rise * 1e3:9.1f} {overshoot * 100:8.1f}% '
                  f'{error * 100:9.4f} % strain ({error / setpoint * 100:.2f} % of setpoint)')
    rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
