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
A casadi solver's functions compiled to machine code, once, and kept in a cache on disk.

casadi evaluates its expression graphs in a virtual machine. The dense SQP's are large
(:mod:`.dense_sqp`: every limit row is a function of every interval, and the SQP asks for
the Hessian of their Lagrangian at each iteration), so that evaluating them was 2/3 of its
time. casadi generates the same functions as C; compiled with the system C compiler
(``$CC``, else ``cc``) at ``-O1`` they take 91 rather than 221 us an iteration on the 49
recorded node requests of 7 intervals (``-O0``: 122 us; ``-O2`` no faster, 3x longer to
compile). Compiling takes 2-13 s for 3-9 intervals of 6 joints, 53 s for 16.

The generated code does the same operations in the same order, and ``-ffp-contract=off``
keeps the compiler from fusing a multiply and an add (as it does by default where the
processor has a fused instruction), so a compiled solve returns the same numbers to the last
bit as the interpreted one: whether a size has been compiled yet changes how fast a plan is,
never the plan.

A library's name hashes what it is made of (casadi's version, the compiler and its flags,
and what its caller passes: the code that builds the expressions and the problem size). It
is written under a temporary name and then renamed, so that a reader finds a whole library
or none, also while another process compiles the same one. Each version of the package or
of casadi compiles libraries of its own (about 5 MB for the planner node's sizes); a
library is marked used whenever it is loaded (:func:`mark_used`), and one unused for
:data:`UNUSED_DAYS` is removed at the next compilation.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import logging
import os
from pathlib import Path
import shlex
import shutil
import signal
import subprocess
import tempfile
import time

logger = logging.getLogger(__name__)

#: The environment variable naming the cache directory (default: ``$XDG_CACHE_HOME`` or
#: ``~/.cache``, then ``jerk_planner``).
CACHE_VARIABLE = 'JERK_PLANNER_CACHE'
#: The C compiler's flags: a shared library, at the optimisation level that pays (above),
#: without fused multiply-adds (the interpreted solver's rounding).
COMPILER_FLAGS = ('-O1', '-ffp-contract=off', '-fPIC', '-shared')
#: The compiler runs at this niceness, below the planner it compiles for.
NICENESS = 10
#: How often a compilation checks whether it is still wanted, s.
POLL_PERIOD = 0.1
#: The cache's folder of the compilations in progress, one folder each, named by the
#: compiling process's id; and the suffix of a library being copied in.
SCRATCH, PARTIAL = '.scratch', '.partial'
#: A library's status: it was in the cache, it has just been compiled, it could not be.
CACHED, COMPILED, FAILED = 'cached', 'compiled', 'failed'
#: A library neither compiled nor loaded for this many days is removed from the cache.
UNUSED_DAYS = 30


def cache_directory() -> Path:
    """Return the directory of the compiled libraries (:data:`CACHE_VARIABLE`)."""
    configured = os.environ.get(CACHE_VARIABLE)
    if configured:
        return Path(configured)
    base = os.environ.get('XDG_CACHE_HOME') or Path.home() / '.cache'
    return Path(base) / 'jerk_planner'


def compiler() -> list[str] | None:
    """Return the C compiler's command (``$CC``, else ``cc``), or None if there is none."""
    return _found(os.environ.get('CC', 'cc'))


@functools.lru_cache(maxsize=8)
def _found(command: str) -> list[str] | None:
    words = shlex.split(command)
    return words if words and shutil.which(words[0]) else None


def library_path(stem: str, *ingredients) -> Path:
    """
    Return where the library ``stem`` made of ``ingredients`` is (or will be) cached.

    ``ingredients``: everything the generated code depends on beyond casadi and the compiler
    (strings and numbers, hashed by their ``repr``).
    """
    import casadi as ca
    digest = hashlib.sha256(repr((ca.__version__, compiler(), COMPILER_FLAGS, ingredients))
                            .encode()).hexdigest()[:16]
    return cache_directory() / f'{stem}-{digest}.so'


def mark_used(path: Path):
    """Mark a library as used now (its modification time), so that it is not pruned."""
    with contextlib.suppress(OSError):
        os.utime(path)


@functools.lru_cache(maxsize=None)
def module_sources(*modules) -> str:
    """Return the hash of these modules' source code: an ingredient of their libraries."""
    import inspect
    return hashlib.sha256(''.join(inspect.getsource(module) for module in modules)
                          .encode()).hexdigest()


def compile_library(solver, path: Path, should_stop=None) -> str:
    """
    Compile ``solver``'s functions (an ``nlpsol``: its NLP and what casadi derived from it).

    Writes the library to ``path`` (see :func:`library_path`) and returns :data:`COMPILED`,
    or logs why it could not (no C compiler, a compiler error, a read-only cache,
    ``should_stop()`` became True: the compiler is then killed) and returns :data:`FAILED`.
    ``casadi.nlpsol(name, plugin, str(path), options)`` loads the solver from it.

    The C source and the compiler's own temporary files are written to a scratch folder
    in the cache (:data:`SCRATCH`), removed afterwards; a process killed meanwhile (the
    planner node under SIGKILL) cannot remove its own, so each compilation first removes
    those of processes that are gone, and the libraries unused for :data:`UNUSED_DAYS`.
    """
    command = compiler()
    if command is None:
        logger.warning('no C compiler (CC=%s): %s is not compiled',
                       os.environ.get('CC', 'cc'), path.name)
        return FAILED
    try:
        scratch = _scratch_folder(path.parent)
        _remove_unused(path.parent)
    except OSError as error:
        logger.warning('cannot write to the solver cache %s: %s', path.parent, error)
        return FAILED
    try:
        return _compile(solver, command, path, scratch, should_stop)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
        with contextlib.suppress(OSError):
            scratch.parent.rmdir()


def _compile(solver, command, path: Path, scratch: Path, should_stop) -> str:
    import casadi as ca
    generator = ca.CodeGenerator('functions.c')
    for function in [solver.oracle()] + [solver.get_function(name)
                                         for name in solver.get_function()]:
        generator.add(function)
    source = generator.generate(str(scratch) + os.sep)
    built, errors = scratch / 'library.so', scratch / 'errors.txt'
    nice = ['nice', '-n', str(NICENESS)] if shutil.which('nice') else []
    with open(errors, 'w') as stderr:
        process = subprocess.Popen(
            [*nice, *command, *COMPILER_FLAGS, source, '-o', str(built), '-lm'],
            stdout=subprocess.DEVNULL, stderr=stderr, start_new_session=True,
            env=dict(os.environ, TMPDIR=str(scratch)))
        if not _finished(process, should_stop):
            logger.info('compiling %s stopped', path.name)
            return FAILED
    if process.returncode != 0:
        logger.warning('compiling %s failed (%s): %s', path.name, shlex.join(command),
                       errors.read_text().strip()[-500:])
        return FAILED
    partial = path.with_name(f'.{path.name}.{os.getpid()}{PARTIAL}')
    try:
        shutil.copyfile(built, partial)
        os.replace(partial, path)
    except OSError as error:
        logger.warning('cannot write %s to the solver cache: %s', path.name, error)
        return FAILED
    return COMPILED


def _scratch_folder(cache: Path) -> Path:
    """Return a new scratch folder in ``cache``, after removing what dead processes left."""
    parent = cache / SCRATCH
    parent.mkdir(parents=True, exist_ok=True)
    for folder in parent.iterdir():
        owner = folder.name.split('-', 1)[0]
        if owner.isdigit() and not _alive(int(owner)):
            shutil.rmtree(folder, ignore_errors=True)
    for partial in cache.glob(f'.*{PARTIAL}'):
        owner = partial.name[:-len(PARTIAL)].rsplit('.', 1)[-1]
        if owner.isdigit() and not _alive(int(owner)):
            with contextlib.suppress(OSError):
                partial.unlink()
    return Path(tempfile.mkdtemp(prefix=f'{os.getpid()}-', dir=parent))


def _remove_unused(cache: Path):
    """
    Remove the libraries in ``cache`` unused for :data:`UNUSED_DAYS` (:func:`mark_used`).

    A process that has one loaded keeps it: the file goes, its mapping stays.
    """
    unused_since = time.time() - UNUSED_DAYS * 86400
    for library in cache.glob('*.so'):
        with contextlib.suppress(OSError):
            if library.stat().st_mtime < unused_since:
                library.unlink()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _finished(process: subprocess.Popen, should_stop) -> bool:
    """Wait for ``process``; kill its process group once ``should_stop()``, return False."""
    while True:
        try:
            process.wait(POLL_PERIOD)
            return True
        except subprocess.TimeoutExpired:
            if should_stop is not None and should_stop():
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
                return False
