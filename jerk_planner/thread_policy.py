# Copyright 2026 jerk_planner developers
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
The package's thread policy: one BLAS/OpenMP thread per process.

The planner's matrices are small (a few hundred rows at most), so BLAS threads only add
hand-offs; on a 2-core machine beside DDS and the servo they oversubscribe the cores (the
streaming simulation of the paper's experiment took 340 ms a horizon with two OpenBLAS
threads against 12 ms with one). They also change the rounding of the solvers, and with it
the local optimum SLSQP ends in: the same stream dropped 17 of 200 plans with two threads
and none with one. So every entry point (the nodes, the CLI, the benchmark, the tests)
calls :func:`apply` first, and the numbers do not depend on the machine's core count.
"""

import os

from threadpoolctl import threadpool_info, threadpool_limits

#: Environment variables read by BLAS and OpenMP libraries loaded later in this process
#: and by its child processes.
THREAD_VARIABLES = ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS')


def apply() -> None:
    """Limit this process (and the processes it starts) to one BLAS and OpenMP thread."""
    for name in THREAD_VARIABLES:
        os.environ[name] = '1'
    threadpool_limits(limits=1)


def thread_counts() -> dict:
    """Return the thread count of every BLAS/OpenMP library loaded, by file path."""
    return {info['filepath']: info['num_threads'] for info in threadpool_info()}
