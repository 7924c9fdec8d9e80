"""The planner's kernels compiled ahead of time, for ``skylap plan`` (see :mod:`.jit`).

:func:`build` runs in a process of its own with numba's JIT: it plans a set of maneuvers (go-to,
interception, sampling, verification) so that every kernel the command reaches is compiled for
the argument types it is called with, then compiles each of those signatures into one extension
module with ``numba.pycc``. Each export is a thin wrapper that calls the JIT kernel, so that the
kernel keeps its own compiler options (``error_model="numpy"``: a division by zero is inf, as in
the JIT build). The module lives in the user's cache directory, named by a hash of the planner's
sources, numba's version and the interpreter, so a changed source is never run stale: it is
simply not found, and numba's JIT is used until it is rebuilt.

``python -m service.planning.aot [--if-missing]`` builds it (``skylap plan`` does on its first
run, and ``make test`` before the tests). ``SKYLAP_AOT=0`` keeps ``skylap plan`` on numba's JIT.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import pathlib
import shutil
import sys
import sysconfig
import tempfile
import time

PACKAGE = pathlib.Path(__file__).parent
#: the modules whose kernels are built (their sources are hashed)
MODULES = ("axis", "decoupling", "generator", "inputs", "intercept", "plan", "speedlimit", "jit", "aot")
MODULE_NAME = "skylap_planner_kernels"


def cache_dir() -> pathlib.Path:
    """Where the module is built: ``$SKYLAP_CACHE`` or ``$XDG_CACHE_HOME/skylap`` (~/.cache/skylap),
    in a folder named by the sources' hash."""
    root = os.environ.get("SKYLAP_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "skylap")
    digest = hashlib.sha256()
    for name in MODULES:
        digest.update((PACKAGE / f"{name}.py").read_bytes())
    numba = importlib.util.find_spec("numba")  # found, not imported
    if numba is not None and numba.origin:
        digest.update(pathlib.Path(numba.origin).with_name("_version.py").read_bytes())
    digest.update(f"{sys.version} {sysconfig.get_platform()}".encode())
    return pathlib.Path(root) / f"planner-{digest.hexdigest()[:16]}"


def _module_path() -> pathlib.Path:
    return cache_dir() / f"{MODULE_NAME}{sysconfig.get_config_var('EXT_SUFFIX')}"


def load():
    """The built module, or None when there is none for these sources."""
    if MODULE_NAME in sys.modules:
        return sys.modules[MODULE_NAME]
    path = _module_path()
    if not path.exists():
        return None
    spec = importlib.util.spec_from_file_location(MODULE_NAME, path)
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ImportError:  # a broken or foreign build: the JIT instead
        return None
    sys.modules[MODULE_NAME] = module
    return module


def exercise() -> None:
    """Plan what ``skylap plan`` plans, so that the JIT compiles every kernel it reaches."""
    import numpy as np

    from .generator import Generator, InitialState, PlannerSettings
    from .inputs import plan_inputs, verify
    from .decoupling import VehicleLimits
    from .intercept import SpaceLimits, plan_interception

    for settings in (PlannerSettings(), PlannerSettings(optimize="none"), PlannerSettings(optimize="alpha"),
                     PlannerSettings(jerk_bound="capped")):
        for start, target in (((0.0, 0.0, 0.0), (10.0, 0.0, 5.0)), ((1.0, -2.0, 3.0), (1.0, -2.0, 2.5))):
            plan = Generator(settings=settings).plan(InitialState(np.array(start), np.array([0.5, 0.0, 0.0])),
                                                     np.array(target))
            verify(plan)
            t = np.linspace(0.0, plan.duration, 7)
            plan.sample(t)
            plan_inputs(plan, t)
    zero = np.zeros(3)
    for space in (None, SpaceLimits(np.full(3, -20.0), np.full(3, 20.0))):
        plan_interception(VehicleLimits(), zero, zero, zero, np.array([3.0, 1.0, 2.0]), 2.0, space)


def build(progress=print) -> pathlib.Path:
    """Compile the kernels :func:`exercise` reaches into the cached module; its path."""
    from numba.core.registry import CPUDispatcher
    from numba.pycc import CC

    from . import jit

    if jit.aot_active():
        raise RuntimeError("build with the JIT kernels: unset SKYLAP_AOT")
    started = time.monotonic()
    progress("compiling the planner's kernels with numba's JIT ...")
    exercise()
    final = cache_dir()
    final.parent.mkdir(parents=True, exist_ok=True)
    out = pathlib.Path(tempfile.mkdtemp(prefix="building-", dir=final.parent))
    cc = CC(MODULE_NAME)
    cc.output_dir = str(out)
    cc.verbose = False
    exported = 0
    for name in MODULES:
        module = sys.modules.get(f"{__package__}.{name}")
        for kernel in vars(module).values() if module else ():
            if not isinstance(kernel, CPUDispatcher) or kernel.py_func.__module__ != module.__name__:
                continue
            signatures = kernel.nopython_signatures
            if len(signatures) != 1:  # one name, one signature: leave the rest to the JIT
                continue
            cc.export(jit.export_name(kernel.py_func), signatures[0])(_forwarder(kernel))
            exported += 1
    progress(f"compiling {exported} kernels ahead of time ...")
    cc.compile()
    try:
        os.replace(out, final)  # whole, or not at all: a concurrent build may have won
    except OSError:
        shutil.rmtree(out, ignore_errors=True)
    for old in final.parent.glob("planner-*"):  # builds for sources that are gone
        if old != final:
            shutil.rmtree(old, ignore_errors=True)
    progress(f"built {final} in {time.monotonic() - started:.0f} s")
    return _module_path()


def _forwarder(kernel):
    """``lambda *args: kernel(*args)`` with the kernel's own arity (pycc needs named arguments)."""
    names = ", ".join(f"a{i}" for i in range(kernel.py_func.__code__.co_argcount))
    scope = {"kernel": kernel}
    exec(f"def forward({names}):\n    return kernel({names})\n", scope)
    return scope["forward"]


if __name__ == "__main__":
    if "--if-missing" in sys.argv[1:] and load() is not None:
        print(_module_path())
    else:
        print(build(lambda text: print(text, file=sys.stderr)))
