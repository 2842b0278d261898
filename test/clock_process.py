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
A /clock of a process of its own, as a simulator publishes it, for the tests.

    python clock_process.py START STEP RATE

publishes rosgraph_msgs/Clock from START s on, in steps of STEP s, RATE
messages per real second, on the domain of ROS_DOMAIN_ID.  It prints
``ready`` once its publisher is up, and answers each line of standard input
``pause`` or ``run`` with ``paused NS`` or ``running NS``: the clock's last
time published, ns.  Clock (the class) starts one and talks to it.
"""

import signal
import subprocess
import sys
import threading
import time

CLOCK_SCRIPT = __file__


class Clock:
    """The process of this script: start, pause, run and stop it."""

    def __init__(self, start, step, rate):
        """Start a clock at ``start`` s in steps of ``step`` s, ``rate`` per real second."""
        self.process = subprocess.Popen(
            [sys.executable, CLOCK_SCRIPT, repr(start), repr(step), repr(rate)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert self.process.stdout.readline().strip() == 'ready'

    def _tell(self, word):
        self.process.stdin.write(word + '\n')
        self.process.stdin.flush()
        answer, nanoseconds = self.process.stdout.readline().split()
        assert answer == {'pause': 'paused', 'run': 'running'}[word]
        return int(nanoseconds)

    def pause(self):
        """Pause the clock; return its time, ns, which it publishes no more after."""
        return self._tell('pause')

    def run(self):
        """Run the clock on from where it paused; return that time, ns."""
        return self._tell('run')

    def stop(self):
        """End the process (SIGINT, as Ctrl-C), whatever its state."""
        self.process.send_signal(signal.SIGINT)
        self.process.communicate(timeout=20.0)


def main(start, step, rate):
    """Publish /clock until SIGINT, pausing and running at the lines of standard input."""
    import rclpy
    from rosgraph_msgs.msg import Clock as ClockMessage

    rclpy.init()
    node = rclpy.create_node('outside_clock')
    publisher = node.create_publisher(ClockMessage, '/clock', 10)
    lock = threading.Lock()
    step_ns = round(step * 1e9)
    state = {'running': True, 'ns': round(start * 1e9) - step_ns}     # the last one published

    def listen():
        for line in sys.stdin:
            with lock:
                state['running'] = line.strip() == 'run'
                print(f'{"running" if state["running"] else "paused"} {state["ns"]}',
                      flush=True)

    threading.Thread(target=listen, daemon=True).start()
    print('ready', flush=True)
    deadline = time.monotonic()
    try:
        while True:
            deadline += 1.0 / rate
            time.sleep(max(deadline - time.monotonic(), 0.0))
            with lock:
                if state['running']:
                    state['ns'] += step_ns
                    message = ClockMessage()
                    message.clock.sec, message.clock.nanosec = divmod(state['ns'], 10 ** 9)
                    publisher.publish(message)
    except KeyboardInterrupt:
        node.destroy_node()
        rclpy.try_shutdown()

if __name__ == '__main__':
    main(*(float(argument) for argument in sys.argv[1:4]))
