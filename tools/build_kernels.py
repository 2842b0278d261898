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
Compile the model's kernels ahead of time, into the hasel_ros that Python imports.

    python tools/build_kernels.py

tools/setup.sh runs it on the install tree right after colcon build (with
tools/env.sh's environment), so that the first run of an executable on a
fresh clone is as quick as every later one: hasel_ros.model.compiled then loads
the extension module compiled_module_name() (hasel_ros/model/_kernels_<digest>,
named after the kernels' sources, compiled.KERNEL_SOURCES) and imports neither
numba nor scipy.
It builds only when that module is missing, in 10-20 s, and removes the
builds of other sources.  Without a C compiler or Python's headers it fills
numba's cache in the package's __pycache__ instead (integrator.warm_up), so
that first run still compiles nothing.
"""

from pathlib import Path
import subprocess
import sys
import sysconfig
import tempfile
import warnings

from hasel_ros.model import integrator

LOADS = 'from hasel_ros.model import integrator; raise SystemExit(not integrator.AHEAD_OF_TIME)'
"""Exits 0 in a new interpreter beside the package if the integrator loads its build."""


def compiler_missing():
    """Return what pycc lacks to build an extension module here, or None."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter('ignore')     # pycc is pending deprecation, still in numba
            from numba.pycc.platform import external_compiler_works
    except ImportError:
        return "numba's pycc, which this numba no longer has"
    if not Path(sysconfig.get_paths()['include'], 'Python.h').is_file():
        return "Python's C headers (Debian: python3-dev)"
    if not external_compiler_works():
        return 'a C and C++ compiler (Debian: build-essential)'
    return None


def build(package):
    """Compile integrator.ENTRY_POINTS with numba's pycc into ``package`` (a directory)."""
    from numba.core.compiler import Flags
    from numba.pycc import CC, compiler

    class KernelFlags(Flags):
        """pycc's flags for an export, with integrator.JIT_OPTIONS' GIL and error model."""

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.release_gil = integrator.JIT_OPTIONS['nogil']
            self.error_model = integrator.JIT_OPTIONS['error_model']

    compiler.Flags = KernelFlags    # pycc takes no options for its exports
    name = integrator.compiled_module_name().rpartition('.')[2]
    with tempfile.TemporaryDirectory(dir=package, prefix='.build-') as scratch:
        cc = CC(name)
        cc.output_dir = scratch
        for kernel, signature in integrator.ENTRY_POINTS.items():
            cc.export(kernel, signature)(getattr(integrator, kernel))
        cc.compile()
        # in place at once: a process that starts meanwhile finds no half-written file
        Path(scratch, cc.output_file).replace(package / cc.output_file)


def main():
    """Build unless the build of this source is there; say what was done."""
    package = Path(integrator.__file__).parent
    current = integrator.compiled_module_name().rpartition('.')[2]
    if not integrator.AHEAD_OF_TIME:
        missing = compiler_missing()
        if missing is None:
            build(package)
            if subprocess.run([sys.executable, '-c', LOADS], cwd=package.parents[1]).returncode:
                print(f'build_kernels: {current} was built but does not load', file=sys.stderr)
                return 1
            print(f'build_kernels: compiled {current} in {package}', file=sys.stderr)
        else:
            integrator.warm_up(batch=True)
            print(f'build_kernels: no ahead-of-time build without {missing}; numba cache '
                  f'filled in {package / "__pycache__"}', file=sys.stderr)
    for stale in package.glob('_kernels_*'):
        if not stale.name.startswith(current + '.'):
            stale.unlink()
    return 0


if __name__ == '__main__':
    sys.exit(main())
