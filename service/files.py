"""Files written so that a crash or an error never tears them, nor an old one they replace."""

from __future__ import annotations

import os
import tempfile


def write_atomically(path: str, text: str, temp_prefix: str = ".skylap-") -> None:
    """Write ``text`` to ``path``: into a temporary file in the same directory, flushed and
    fsynced, then renamed over ``path``. A failure leaves the old file, or none, and no
    temporary file behind."""
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=temp_prefix, suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
