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
Where the compiled kernels come from: the ahead-of-time build, else numba at run time.

The kernels that Python calls (hasel_ros.model.integrator.ENTRY_POINTS) are
compiled ahead of time by tools/build_kernels.py, which tools/setup.sh runs
on the install tree, into the extension module compiled_module_name()
names after the kernels' sources (KERNEL_SOURCES).  A process that finds it
imports neither numba nor the scipy that numba loads, and jit() leaves the
kernel modules' functions plain Python, for integrator to replace its entry
points with the build's.  Without it, jit() is numba.njit with JIT_OPTIONS
(cache=True: compiled once per machine and kept on disk; nogil, so threads
run kernels on several cores at once), compiling at the first call or
loading from numba's cache.
"""

import hashlib
import importlib
from pathlib import Path

KERNEL_SOURCES = ('geometry.py', 'kernels.py', 'rodas4.py', 'stepping.py', 'integrator.py')
"""The sources in this package whose code (or constants) the kernels compile in."""

JIT_OPTIONS = {'cache': True, 'nogil': True, 'error_model': 'numpy'}
"""numba's options for every kernel; the ahead-of-time build compiles the entry points alike."""


def compiled_module_name():
    """Return the name of the ahead-of-time build of the kernels: <package>._kernels_<digest>."""
    digest = hashlib.sha256()
    for source in KERNEL_SOURCES:
        digest.update(Path(__file__).with_name(source).read_bytes())
    return f'{__package__}._kernels_{digest.hexdigest()[:16]}'


try:
    module = importlib.import_module(compiled_module_name())
except ImportError:
    module = None

AHEAD_OF_TIME = module is not None
"""Whether the entry points are the ahead-of-time build (else numba's, compiled at run time)."""

if AHEAD_OF_TIME:
    def jit(function):
        """Leave ``function`` plain Python: the ahead-of-time build replaces the entry points."""
        return function
else:
    import numba
    jit = numba.njit(**JIT_OPTIONS)
