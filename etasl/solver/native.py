"""Native code for a compiled problem: CasADi's C code generation, built with the system C compiler.

The SX virtual machine evaluates the demonstrator's QP data in about 20 µs; the generated C code in
about 2 µs, after a build of about 1 s. The controller starts with the virtual machine and swaps in
the native function when its build has finished (in a background thread), so start-up stays fast.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import threading
from pathlib import Path
from typing import Callable

import casadi as ca

from ..errors import ControllerError

COMPILER_FLAGS = ("-O1", "-fPIC", "-shared")


def compiler() -> str | None:
    """The C compiler to use, or None when the machine has none."""
    return shutil.which("cc") or shutil.which("gcc") or shutil.which("clang")


def build_native(function: ca.Function) -> ca.Function:
    """The same function as a shared library; raises ControllerError when it cannot be built."""
    cc = compiler()
    if cc is None:
        raise ControllerError("no C compiler found for native code")
    directory = Path(tempfile.mkdtemp(prefix="etasl-native-"))
    try:
        source = directory / f"{function.name()}.c"
        generator = ca.CodeGenerator(source.name, {"with_header": False})
        generator.add(function)
        generator.generate(str(directory) + "/")
        library = directory / f"{function.name()}.so"
        done = subprocess.run([cc, *COMPILER_FLAGS, str(source), "-o", str(library)], capture_output=True, text=True)
        if done.returncode != 0:
            raise ControllerError(f"native code build failed: {done.stderr.strip()[:500]}")
        return ca.external(function.name(), str(library))
    finally:
        shutil.rmtree(directory, ignore_errors=True)  # the loaded library stays mapped


def build_in_background(function: ca.Function, done: Callable[[ca.Function | None, str | None], None]) -> threading.Thread:
    """Builds the native function in a daemon thread; ``done(function, error)`` is called at the end."""

    def work() -> None:
        try:
            done(build_native(function), None)
        except (ControllerError, RuntimeError, OSError) as error:
            done(None, str(error))

    thread = threading.Thread(target=work, name=f"native-{function.name()}", daemon=True)
    thread.start()
    return thread
