"""How the planner's kernels are compiled: numba's JIT, or the same kernels ahead of time.

Every kernel is written once, as a numba ``@njit`` function, and decorated with :func:`njit`
here. A process that flies (the daemon, the fast-time harness, the tests) uses numba's JIT,
compiled on first use and cached on disk. ``skylap plan`` is a one-shot process, whose start-up
numba's import and target initialisation would dominate (0.67 s of about 1.0 s): it sets
``SKYLAP_AOT=1`` before importing the planner, and the kernels then come from the extension
module :mod:`service.planning.aot` compiled from these same functions, when one is built for
these sources; numba's JIT otherwise. Numba is not imported at all in the first case.
"""

from __future__ import annotations

import os

AOT_ENV = "SKYLAP_AOT"
_UNRESOLVED = object()
_AOT = _UNRESOLVED  #: the ahead-of-time module, None for the JIT: chosen by the first kernel


def _aot_module():
    global _AOT
    if _AOT is _UNRESOLVED:
        from . import aot

        _AOT = aot.load() if os.environ.get(AOT_ENV) == "1" else None
    return _AOT


def njit(**options):
    """``numba.njit(**options)``, or the kernel's ahead-of-time build (see the module)."""
    def decorate(function):
        module = _aot_module()
        if module is not None:
            # A kernel that no exported one is (the AOT build's callers reach it compiled)
            # stays a Python function: correct, if ever called from Python, only slower.
            return getattr(module, export_name(function), function)
        from numba import njit as numba_njit

        return numba_njit(**options)(function)
    return decorate


def export_name(function) -> str:
    """The kernel's name in the ahead-of-time module: ``<module>__<function>``."""
    return f"{function.__module__.rsplit('.', 1)[-1]}__{function.__name__}"


def aot_active() -> bool:
    return _aot_module() is not None
