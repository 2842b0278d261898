#!/usr/bin/env python3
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
Compute hasel_ros/transition_table.npz from the model.

Run from the repository root: ``python tools/make_transition_table.py``.
The grid is log-spaced in phi and in the damping number eta * tau_v / tau_i;
every node is a direct, event-located simulation
(hasel_ros.prediction.normalized_transition_times).
"""

from multiprocessing import Pool
from pathlib import Path
import sys

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from hasel_ros import prediction  # noqa: E402

PHI = np.geomspace(0.2, 10.0, 48)
DAMPING = np.geomspace(1e-7, 10.0, 97)


def _node(point):
    return prediction.normalized_transition_times(*point)


def main():
    """Compute every grid node on all cores and write the table."""
    points = [(phi, damping) for phi in PHI for damping in DAMPING]
    with Pool() as pool:
        times = np.array(pool.map(_node, points, chunksize=16))
    shape = (PHI.size, DAMPING.size)
    table = prediction.TransitionTable(PHI, DAMPING, times[:, 0].reshape(shape),
                            times[:, 1].reshape(shape))
    table.save(prediction.TABLE_PATH)
    print(f'wrote {prediction.TABLE_PATH} ({PHI.size} x {DAMPING.size} nodes)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
