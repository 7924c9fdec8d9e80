"""``--realtime``: a real-time scheduling class and locked memory, where the OS allows them.

The daemon shares its computer with vision, logging and the autopilot's own link; under load, a
time-sharing process waits behind the others for whole scheduler slices. SCHED_FIFO (needs
CAP_SYS_NICE or an rtprio limit) runs it as soon as it is ready; locking its memory
(CAP_IPC_LOCK or a memlock limit) keeps page faults out of the tick. What is not permitted is
said once, and the daemon carries on without it: a nice level is the fallback.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import logging
import os

log = logging.getLogger("skylap.realtime")

FIFO_PRIORITY = 50  #: above ordinary real-time helpers (1-49), below the kernel's own threads
FALLBACK_NICE = -10
MCL_CURRENT, MCL_FUTURE = 1, 2


def request_realtime(priority: int = FIFO_PRIORITY) -> list[tuple[bool, str]]:
    """Ask for SCHED_FIFO at ``priority`` and mlockall; (granted, what) for each, also logged
    (a refusal at WARNING)."""
    outcome = []
    try:
        # Children (a SITL, helpers) fall back to the normal class: a real-time busy child
        # would starve the machine.
        policy = os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0)
        os.sched_setscheduler(0, policy, os.sched_param(priority))
        outcome.append((True, f"scheduling: SCHED_FIFO priority {priority}"))
    except (OSError, AttributeError) as exc:
        try:
            os.nice(FALLBACK_NICE - os.nice(0))
            fallback = f"nice {os.nice(0)}"
        except OSError:
            fallback = f"nice {os.nice(0)} (unchanged)"
        outcome.append((False, f"scheduling: SCHED_FIFO not permitted ({exc}); {fallback} instead"))
    libc_name = ctypes.util.find_library("c")
    libc = ctypes.CDLL(libc_name, use_errno=True) if libc_name else None
    if libc is not None and libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
        outcome.append((True, "memory: locked"))
    else:
        err = ctypes.get_errno() if libc is not None else 0
        outcome.append((False, f"memory: not locked ({os.strerror(err) if err else 'no libc'})"))
    for granted, what in outcome:
        (log.info if granted else log.warning)("realtime: %s", what)
    return outcome
