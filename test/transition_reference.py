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

"""The tests' independent reference for transition times: tools/make_transition_table.py."""

import importlib.util
from pathlib import Path


def _load_tool():
    """Import tools/make_transition_table.py: the table's builder and its reference solver."""
    path = Path(__file__).resolve().parent.parent / 'tools' / 'make_transition_table.py'
    spec = importlib.util.spec_from_file_location('make_transition_table', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


reference_transition_times = _load_tool().reference_transition_times
"""(t_R, t_F) / tau_i of (phi, damping): event-located scipy simulations at rtol 1e-10."""
