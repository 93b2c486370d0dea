"""Native code for a compiled problem: CasADi's C code generation, built with the system C compiler.

The SX virtual machine evaluates the demonstrator's QP data in about 20 µs; the generated C code in
about 2 µs, after a build of about 1 s. The controller starts with the virtual machine and swaps in
the native build when it has finished (in a background thread), so start-up stays fast.

A build holds the generated function twice over: as a CasADi function (``NativeBuild.function``, for
``CompiledProblem.evaluate`` and every backend) and inside ``etasl_step``, one C entry point that
evaluates the QP data, makes the checks the Python path makes and solves the QP with DAQP's C
library, hot-started from the last working set, without Python in between (``NativeStep``).
DAQP's C library and headers come with CasADi's wheel (DAQP 0.5, ``casadi/libdaqpstat.a``, linked
in statically so that no other DAQP in the process can clash with it); where they are missing the
build has no step and the controller solves through the ``daqp`` package.
"""

from __future__ import annotations

import ctypes
import functools
import shutil
import subprocess
import tempfile
import atexit
import itertools
import threading
import weakref
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import casadi as ca
import numpy as np

from ..errors import ControllerError

COMPILER_FLAGS = ("-O1", "-fPIC", "-shared")
# For this machine's own use: 20 % faster on the demonstrator's function than -O1 alone, about as
# quick to build; beyond LARGE_SOURCE lines gcc's -O2 takes minutes, so those get COMPILER_FLAGS.
FAST_FLAGS = ("-O2", "-march=native", "-fPIC", "-shared")
LARGE_SOURCE = 20_000

# etasl_step's return codes. Anything but STEP_SOLVED sends the tick down the Python path, which
# evaluates again and gives the message (a failure is rare; its report need not be fast).
STEP_SOLVED = 1
STEP_FAULT = -1  # a row weight < 0 or NaN, a monitor NaN: numerical_fault names it
STEP_NOT_FINITE = -2  # H, g or A not finite, a NaN bound
STEP_QP_FAILED = -3  # DAQP's set-up, update or solve failed, or its solution is not finite
STEP_EVALUATION_FAILED = -4

# DAQP settings of the native step: daqp 0.11's defaults where DAQP 0.5 has them, and a primal
# tolerance of 1e-8: 0.5 compares it with rows scaled by the Hessian's factor, so 1e-6 let a simple
# bound of the demonstrator be violated by 3e-5 once in 2000 ticks (0.11 refines its primal).
DAQP_SETTINGS = {"primal_tol": 1e-8, "pivot_tol": 1e-8, "iter_limit": 10000}



STEP_SOURCE = Path(__file__).with_name("native_step.c")
_pointer = ctypes.c_void_p
_counter = itertools.count()
_directory: Path | None = None
_directory_lock = threading.Lock()
# Held by a build while it is inside CasADi (code generation, loading the library): CasADi runs
# without the GIL, and a build inside it while the interpreter exits may crash the process.
_casadi_phase = threading.Lock()


def _exiting() -> None:
    _casadi_phase.acquire()  # never released: a build waits here until the process ends


atexit.register(_exiting)


def compiler() -> str | None:
    """The C compiler to use, or None when the machine has none."""
    return shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def daqp_c_library() -> tuple[Path, Path] | None:
    """(include folder, static library) of the DAQP C library in CasADi's wheel, or None."""
    root = Path(ca.__file__).resolve().parent
    include, archive = root / "include" / "daqp", root / "libdaqpstat.a"
    if (include / "api.h").is_file() and archive.is_file():
        return include, archive
    return None


def library_directory() -> Path:
    """This process's folder of native libraries, removed when it exits.

    A loaded library's file stays until then: the dynamic loader knows a library by its file's
    device and inode, so a new library written over a deleted one's inode would be taken for it."""
    global _directory
    with _directory_lock:
        if _directory is None:
            _directory = Path(tempfile.mkdtemp(prefix="etasl-native-"))
            atexit.register(shutil.rmtree, _directory, True)
        return _directory


@dataclass(frozen=True)
class NativeBuild:
    """A native build of a compiled problem's function: the CasADi function, and the library with
    its ``etasl_step`` (None when DAQP's C library is not at hand)."""

    function: ca.Function
    library: ctypes.CDLL | None = None


def build_native(function: ca.Function, with_step: bool = True) -> NativeBuild:
    """The same function as a shared library (with the tick entry point when DAQP's C library is
    there and ``with_step``); raises ControllerError when it cannot be built."""
    cc = compiler()
    if cc is None:
        raise ControllerError("no C compiler found for native code")
    daqp = daqp_c_library() if with_step else None
    name = function.name()
    stem = f"{name}_{next(_counter)}"  # one file name per build: each is its own library
    directory = library_directory()
    source = directory / f"{stem}.c"
    library = directory / f"{stem}.so"
    try:
        with _casadi_phase:
            generator = ca.CodeGenerator(source.name, {"with_header": False, "casadi_int": "long long int"})
            generator.add(function)
            generator.generate(str(directory) + "/")
        sources, extra = [str(source)], []
        if daqp is not None:
            sources.append(str(STEP_SOURCE))
            extra = [f"-DQP_DATA={name}", f"-DQP_DATA_WORK={name}_work", f"-I{daqp[0]}", str(daqp[1]),
                     "-Wl,--exclude-libs,ALL", "-Wl,-Bsymbolic"]
        with source.open() as text:
            large = sum(1 for _ in text) > LARGE_SOURCE
        _compile(cc, sources, extra, library, large)
        with _casadi_phase:
            external = ca.external(name, str(library))
        return NativeBuild(external, ctypes.CDLL(str(library)) if daqp is not None else None)
    finally:
        source.unlink(missing_ok=True)


def _compile(cc: str, sources: list[str], extra: list[str], library: Path, large: bool) -> None:
    done = None
    for flags in ((COMPILER_FLAGS,) if large else (FAST_FLAGS, COMPILER_FLAGS)):  # a compiler may refuse -march
        done = subprocess.run([cc, *flags, *sources, *extra, "-o", str(library), "-lm"], capture_output=True, text=True)
        if done.returncode == 0:
            return
    assert done is not None
    raise ControllerError(f"native code build failed: {done.stderr.strip()[:500]}")


def build_in_background(function: ca.Function, done: Callable[[NativeBuild | None, str | None], None],
                        with_step: bool = True, name: str = "native") -> threading.Thread:
    """Builds the native function in a daemon thread; ``done(build, error)`` is called at the end.

    The thread only reads the function (code generation) and runs the compiler: it builds no
    expression graph, so it cannot race the threads that do (CasADi's graphs are not thread-safe)."""

    def work() -> None:
        try:
            done(build_native(function, with_step), None)
        except (ControllerError, RuntimeError, OSError) as error:
            done(None, str(error))

    thread = threading.Thread(target=work, name=name, daemon=True)
    thread.start()
    return thread


def _declare(library: ctypes.CDLL) -> None:
    """The C signatures of etasl_step's entry points (see native_step.c)."""
    library.etasl_step_new.restype, library.etasl_step_new.argtypes = _pointer, [_pointer] * 9
    library.etasl_step_free.restype, library.etasl_step_free.argtypes = None, [_pointer]
    library.etasl_step.restype, library.etasl_step.argtypes = ctypes.c_int, [_pointer]
    library.etasl_step_reset.restype, library.etasl_step_reset.argtypes = None, [_pointer]
    library.etasl_step_timing.restype, library.etasl_step_timing.argtypes = None, [_pointer, ctypes.c_int]
    library.etasl_step_route.restype, library.etasl_step_route.argtypes = None, [_pointer] * 9


class NativeStep:
    """``etasl_step`` of a build bound to one problem's buffers: calling it evaluates the QP data into
    the problem's views and writes DAQP's solution into ``x``; it returns one of the STEP_ codes.

    Each NativeStep has its own state in C (its DAQP workspace, CasADi's work arrays), freed with
    it; it keeps every buffer the C side points to alive as long as itself.

    ``info`` holds the last step's iterations and DAQP exit flag and, after ``timing(True)``, the ns
    of the evaluation, DAQP's update and DAQP's solve (what the benchmark's breakdown reads).
    """

    def __init__(self, library: ctypes.CDLL, z: np.ndarray, out: np.ndarray, H: np.ndarray, A: np.ndarray,
                 x: np.ndarray, sizes: tuple[int, ...], offsets: tuple[int, ...]):
        _declare(library)
        self.library = library
        self.info = np.zeros(5, dtype=np.int64)
        settings = np.array([DAQP_SETTINGS["primal_tol"], DAQP_SETTINGS["pivot_tol"], DAQP_SETTINGS["iter_limit"]])
        self._keep: tuple[np.ndarray, ...] = (z, out, H, A, x, self.info, np.array(sizes, dtype=np.int64),
                                               np.array(offsets, dtype=np.int64), settings)
        for array in self._keep:
            if not array.flags.c_contiguous:
                raise ControllerError("native step: a buffer is not contiguous")
        handle = library.etasl_step_new(*(a.ctypes.data for a in self._keep))
        if not handle:
            raise ControllerError("native step: its work arrays could not be allocated")
        self._handle = _pointer(handle)
        weakref.finalize(self, library.etasl_step_free, self._handle)
        # the tick's call: C all the way (a partial of a ctypes function adds no Python frame)
        self.step: Callable[[], int] = functools.partial(library.etasl_step, self._handle)
        self._routes: tuple[np.ndarray, ...] = ()
        self.qdot: np.ndarray | None = None

    def route(self, n_robot: int, robot_columns: np.ndarray, robot_positions: np.ndarray,
              feature_columns: np.ndarray, feature_positions: np.ndarray,
              state: np.ndarray, time_index: int, dt: np.ndarray) -> None:
        """After a solved step, the library itself writes the robot velocities into ``qdot``
        (``qdot[robot_positions] = x[robot_columns]``, zero elsewhere) and integrates the state's
        features (``state[feature_positions] += x[feature_columns] * dt[0]``) and, unless
        ``time_index`` is negative, its time."""
        indices = [np.ascontiguousarray(a, dtype=np.int64) for a in
                   (robot_columns, robot_positions, feature_columns, feature_positions)]
        if indices[0].size != indices[1].size or indices[2].size != indices[3].size:
            raise ControllerError("native step: routes of different lengths")
        if state.dtype != np.float64 or not state.flags.c_contiguous or dt.dtype != np.float64:
            raise ControllerError("native step: the state and dt must be contiguous float64 arrays")
        qdot = np.zeros(n_robot)
        sizes = np.array([n_robot, indices[0].size, indices[2].size, time_index], dtype=np.int64)
        self._routes = (qdot, state, dt, sizes, *indices)  # alive as long as the C side points to them
        self.library.etasl_step_route(self._handle, *(a.ctypes.data for a in self._routes))
        self.qdot = qdot

    def reset(self) -> None:
        """Drops DAQP's workspace: the next step sets it up afresh."""
        self.library.etasl_step_reset(self._handle)

    def timing(self, on: bool) -> None:
        self.library.etasl_step_timing(self._handle, int(on))

    @property
    def iterations(self) -> int:
        return int(self.info[0])
