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
Whether the plant that takes the command node's strain goals runs the strain controller.

The command node's closed loop sends its goals on ``joint_commands`` to the
plant's loop, which runs the controller only in ``control_mode: strain``.
PlantController looks, every PERIOD s of steady time, for the nodes that
subscribe to that topic and asks each for its ``control_mode`` parameter
(rcl_interfaces/GetParameters); a subscriber without one is not a plant.
``state`` is then STRAIN (a plant runs the controller, none runs voltage),
VOLTAGE (a plant takes voltages only: the goals do nothing), NO_PLANT (no
plant subscribes) or UNKNOWN (no answer yet); each change is logged once,
VOLTAGE as an ERROR.
"""

from rcl_interfaces.msg import ParameterType
from rcl_interfaces.srv import GetParameters
from rclpy.clock import Clock, ClockType

from hasel_ros.nodes import diagnostics

PERIOD = 1.0
"""s of steady time between two looks at the plants."""

STRAIN, VOLTAGE, NO_PLANT, UNKNOWN = 'strain', 'voltage', 'no plant', 'unknown'
"""PlantController.state."""


def _full_name(namespace, name):
    return namespace.rstrip('/') + '/' + name


class PlantController:
    """The control_mode of the plants that subscribe to ``topic`` (module docstring)."""

    def __init__(self, node, topic):
        """Look on ``node`` every PERIOD s, from the first period on, while ``active``."""
        self._node, self._topic = node, topic
        self._clients = {}              # plant's full name -> GetParameters client
        self.modes = {}
        """{plant's full name: its control_mode}, of those that answered."""
        self.state = UNKNOWN
        self.active = False
        """Whether to look (the command node has a joint in closed loop)."""
        self._timer = node.create_timer(PERIOD, self.look,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def look(self):
        """Ask each subscriber of the topic for its control_mode; update ``state``."""
        if not self.active:
            return
        topic = self._node.resolve_topic_name(self._topic)
        names = {_full_name(info.node_namespace, info.node_name)
                 for info in self._node.get_subscriptions_info_by_topic(topic)}
        for name in set(self._clients) - names:
            self._node.destroy_client(self._clients.pop(name))
            self.modes.pop(name, None)
        for name in names:
            client = self._clients.get(name)
            if client is None:
                client = self._clients[name] = self._node.create_client(
                    GetParameters, f'{name}/get_parameters')
            if client.service_is_ready():
                future = client.call_async(GetParameters.Request(names=['control_mode']))
                future.add_done_callback(lambda done, name=name: self._take(name, done))
        if not names:
            self._set(NO_PLANT)

    def _take(self, name, future):
        response = future.result()
        if name not in self._clients or response is None:
            return
        [value] = response.values or [None]
        if value is not None and value.type == ParameterType.PARAMETER_STRING:
            self.modes[name] = value.string_value
        else:
            self.modes.pop(name, None)          # a subscriber that is no plant
        voltage = [plant for plant, mode in self.modes.items() if mode == 'voltage']
        self._set(VOLTAGE if voltage else STRAIN if self.modes else NO_PLANT)

    def describe(self):
        """Return (diagnostics level, one line for a human) of ``state``."""
        if self.state == STRAIN:
            return diagnostics.OK, 'goals to the strain controller of ' + ', '.join(
                sorted(self.modes))
        if self.state == VOLTAGE:
            plants = ', '.join(sorted(plant for plant, mode in self.modes.items()
                                      if mode == 'voltage'))
            return diagnostics.ERROR, (f'{plants} runs control_mode voltage: no strain '
                                       f'controller takes the goals on {self._topic} (set '
                                       'control_mode:=strain there)')
        if self.state == NO_PLANT:
            return diagnostics.WARN, f'no plant subscribes to {self._topic}'
        return diagnostics.WARN, 'asking the plant for its control_mode'

    def _set(self, state):
        if state == self.state:
            return
        self.state = state
        level, line = self.describe()
        logger = self._node.get_logger()
        if level == diagnostics.ERROR:
            logger.error(line)
        elif level == diagnostics.WARN:
            logger.warning(line)
        else:
            logger.info(line)
