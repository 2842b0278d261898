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
Strain control in the plant's loop: one StrainController per joint, run on every sample.

As ros2_control's controller manager runs read -> update -> write next to
the hardware, the plant's loop (hasel_ros.plant_loop), in ``control_mode:
strain``, gives JointControl each sample just read and offers the voltages
it returns to the joints' guards, which apply them from that sample on.
The controller is hasel_ros.control.strain_control's; its measurement is
the sample itself (a sensing strip's lock-in estimate: as old as its lag),
and its output acts from that sample on (``output_delay`` half a sample
period: the zero-order hold's).  A joint with a separate sensing electrode
pair is modelled as its drive pair moves (SensingElectrode.drive_model:
the full-width model under sqrt(1 - share) of the voltage).

Goals come from any thread through ``offer``: Setpoints (a strain per
joint) and Trajectory (timed strains per joint, hasel_ros.control.trajectory).
A goal is a command: a joint without a new one for ``command_timeout``
(a trajectory counts until its last point) gets no voltage, so its guard's
watchdog holds 0 V, and its controller starts over.  A hold on a joint's
guard (emergency stop, fault, not active) drops its goal and its
controller's state (no wind-up): after the hold, 0 V until a new goal.
"""

from collections import deque
from dataclasses import dataclass
import math

import numpy as np

from hasel_ros.control.feedback import linalg
from hasel_ros.control.model_inversion import shape_lists, strain_alpha
from hasel_ros.control.strain_control import StrainController
from hasel_ros.control.trajectory import reachable_strain, scipy_interpolate, StrainTrajectory

GOAL_QUEUE = 256
"""Goals that wait for the next sample at most (older ones are dropped)."""


@dataclass(frozen=True)
class Setpoints:
    """Strain setpoints (dimensionless) of some joints: {joint index: strain}."""

    strains: dict


@dataclass(frozen=True)
class Trajectory:
    """Timed strain points of some joints: ``times`` (s on the loop's clock), {index: strains}."""

    times: np.ndarray
    strains: dict


STOP = 'stop'
"""An output of JointControl.step: command 0 V at once (the controller's feedback is stale)."""


@dataclass
class JointGoal:
    """What one joint's controller follows, and since when."""

    setpoint: float = None
    """The strain setpoint; None while it follows a trajectory or has no goal."""

    trajectory: StrainTrajectory = None
    """The trajectory it follows (None for a setpoint)."""

    received: float = None
    """s, loop time of the last goal (None: no goal); a trajectory's lasts until its end."""

    dropped: str = ''
    """Why the last goal was dropped ('' if none was)."""


def prepare_first_move():
    """
    Fill the process's caches that the first sample of a move or trajectory would fill.

    The model's shape table and its lists for one alpha
    (model_inversion.shape_lists, 7-30 ms of Python), scipy.linalg (the
    first move's DeviationPredictor) and scipy.interpolate (the first
    trajectory), each 0.2-0.5 s to import: a
    JointControl fills them when it is built and when it is unpickled in
    another process (hasel_ros.loop_process's child), so that the sampling
    thread does not.
    """
    shape_lists()
    linalg()
    scipy_interpolate()


class JointControl:
    """The joints' strain controllers, stepped on the plant's samples (module docstring)."""

    def __init__(self, stacks, settings, command_timeout, sample_period, electrodes=None):
        """
        One StrainController per joint.

        ``stacks``: each joint's hasel_ros.model.actuator.PouchStack (its
        strain is the stroke over the stack's rest length); ``settings``:
        each joint's CONTROL_SETTINGS (max_voltage included; output_delay is
        half of ``sample_period``, s); ``command_timeout``
        (s): the age of the last goal beyond which a joint gets no voltage;
        ``electrodes``: each joint's separate sensing electrode pair
        (hasel_ros.sensing.electrode.SensingElectrode, None: none; default
        none), whose drive pair the joint's controller models.
        ValueError naming the joint's index for a bad setting.
        """
        electrodes = [None] * len(stacks) if electrodes is None else list(electrodes)
        self.controllers = []
        self.reachable = []
        """Largest strain each joint holds at its max_voltage: goals beyond are refused."""
        self.scales = [1.0 if electrode is None else electrode.drive_scale
                       for electrode in electrodes]
        """Each joint's drive voltage on its controller's model: sqrt(1 - share) with a strip."""
        for index, (stack, own, electrode) in enumerate(zip(stacks, settings, electrodes)):
            model = (stack.model_pouch if electrode is None
                     else electrode.drive_model(stack.model_pouch))
            own = dict(own, output_delay=0.5 * sample_period,
                       max_voltage=own['max_voltage'] * self.scales[index])
            try:
                self.controllers.append(StrainController(model, **own))
            except ValueError as error:
                raise ValueError(f'joint {index}: {error}') from None
            self.reachable.append(reachable_strain(model, own['max_voltage']))
        self.rest_lengths = np.array([stack.rest_length for stack in stacks])
        """Each joint's rest length, m: a position (stroke, m) over it is the strain."""
        self.command_timeout = float(command_timeout)
        prepare_first_move()
        self.goals = [JointGoal() for _ in self.controllers]
        self._queue = deque(maxlen=GOAL_QUEUE)

    def __setstate__(self, state):
        """Take a pickled JointControl's ``state``; prepare this process for its first move."""
        self.__dict__.update(state)
        prepare_first_move()

    def __len__(self):
        """Return the number of joints."""
        return len(self.controllers)

    # goals, from any thread -----------------------------------------------------------

    def check_setpoint(self, index, strain):
        """Return ``strain`` as a float; ValueError unless joint ``index`` can hold it."""
        if isinstance(strain, bool) or not isinstance(strain, (int, float, np.floating)):
            raise ValueError(f'a strain setpoint is a number, not {strain!r}')
        strain = float(strain)
        if not 0.0 <= strain <= self.reachable[index]:
            raise ValueError(f'strain setpoint {strain!r} is outside the reachable '
                             f'[0, {self.reachable[index]:.4g}]')
        return strain

    def offer(self, goal):
        """Hand ``goal`` (Setpoints or Trajectory, checked) to the next sample."""
        self._queue.append(goal)

    @property
    def waiting(self):
        """Whether a goal waits for the next sample."""
        return bool(self._queue)

    # the loop ---------------------------------------------------------------------------

    def step(self, now, strokes, velocities, applied, held, measured_at=None):
        """
        Return each joint's output at ``now`` (s): a voltage (V), STOP, or None (no goal).

        ``strokes`` (m) and ``velocities`` (m/s) are the sample just read
        (``measured_at[i]``, s: when joint i's was taken, default ``now``),
        ``applied`` the voltages applied up to it (V), ``held[i]`` whether
        joint i's guard holds 0 V.  Alongside: ``command_times()``, when
        each joint's goal came (the guards' watchdog counts from it).
        """
        measured_at = [now] * len(self) if measured_at is None else measured_at
        strains = np.asarray(strokes) / self.rest_lengths
        rates = np.asarray(velocities) / self.rest_lengths
        while self._queue:
            self._take(self._queue.popleft(), now, strains)
        outputs = []
        for index, (controller, goal) in enumerate(zip(self.controllers, self.goals)):
            if held[index] or goal.received is None:
                if goal.received is not None:
                    self._drop(index, 'the guard held 0 V')
                outputs.append(None)
                continue
            if now - goal.received > self.command_timeout:
                self._drop(index, f'no goal for over {self.command_timeout:g} s')
                outputs.append(None)
                continue
            if goal.trajectory is not None:
                goal.received = max(goal.received, min(now, goal.trajectory.start
                                                       + goal.trajectory.duration))
            scale = self.scales[index]
            voltage = controller.update(now, strains[index], goal.setpoint, rates[index],
                                        measured_at[index], applied[index] * scale) / scale
            outputs.append(STOP if voltage == 0.0 and controller.status.stale else voltage)
        return outputs

    def reset(self):
        """Drop every goal, waiting or followed, and the controllers' state."""
        self._queue.clear()
        for index in range(len(self)):
            self._drop(index, '')

    def command_times(self):
        """Return, per joint, the loop time (s) of its last goal, or None."""
        return [goal.received for goal in self.goals]

    def _take(self, goal, now, strains):
        if isinstance(goal, Setpoints):
            for index, strain in goal.strains.items():
                self.goals[index] = JointGoal(setpoint=strain, received=now)
            return
        for index, points in goal.strains.items():
            controller, own = self.controllers[index], self.goals[index]
            if own.received is not None:
                alpha, rate = controller.reference_at(now)
            else:
                measured = strains[index] if math.isfinite(strains[index]) else 0.0
                alpha, rate = strain_alpha(measured), 0.0
            if goal.times[-1] <= now:       # over before it came: its last point
                self.goals[index] = JointGoal(setpoint=float(points[-1]), received=now)
                continue
            trajectory = StrainTrajectory.plan(now, alpha, rate, goal.times, points)
            controller.follow(trajectory)
            self.goals[index] = JointGoal(trajectory=trajectory, received=now)

    def _drop(self, index, why):
        self.controllers[index].reset()
        self.goals[index] = JointGoal(dropped=why)

    # diagnostics -----------------------------------------------------------------------

    def status(self, index, now):
        """Return {name: value} of joint ``index``'s controller at ``now`` (s) for diagnostics."""
        goal, status = self.goals[index], self.controllers[index].status
        if goal.trajectory is not None:
            kind, target = 'trajectory', goal.trajectory.final_strain
        elif goal.received is not None:
            kind, target = 'setpoint', goal.setpoint
        else:
            kind, target = 'none' + (f' ({goal.dropped})' if goal.dropped else ''), math.nan
        return {'goal': kind, 'setpoint': target, 'reference': status.reference,
                'tracking error': math.nan if status.error is None else status.error,
                'goal age (s)': math.nan if goal.received is None else now - goal.received,
                'controller': status.mode, 'saturated': status.saturated,
                'gain correction': status.gain_correction}
