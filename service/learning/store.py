"""Learnt corrections on disk: one JSON file, versioned, written atomically.

Entries are keyed by mission and learner settings (order, model). A save writes a temporary file
in the same directory, flushes and fsyncs it, then renames it over the old one, so a crash leaves
either the old or the new file, never a torn one. A file that cannot be read, has another format
or version, or fails its checksum raises :class:`CorruptStoreError`; it is never silently used
or overwritten.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile

FORMAT, VERSION = "skylap-learning", 1


class CorruptStoreError(ValueError):
    """The learning file exists but cannot be trusted; the message says why."""


def _digest(entries: dict) -> str:
    return hashlib.sha256(json.dumps(entries, sort_keys=True).encode()).hexdigest()


class LearningStore:
    def __init__(self, path: str):
        self.path = path

    def load(self) -> dict:
        """All entries ({} when the file does not exist)."""
        if not os.path.exists(self.path):
            return {}
        try:
            with open(self.path, encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise CorruptStoreError(f"{self.path}: unreadable ({exc})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise CorruptStoreError(f"{self.path}: not a {FORMAT} file")
        if data.get("version") != VERSION:
            raise CorruptStoreError(f"{self.path}: version {data.get('version')!r}, this skylap "
                                    f"reads version {VERSION}")
        entries = data.get("entries")
        if not isinstance(entries, dict) or data.get("sha256") != _digest(entries):
            raise CorruptStoreError(f"{self.path}: checksum mismatch (edited or truncated)")
        return entries

    def get(self, key: str) -> dict | None:
        return self.load().get(key)

    def put(self, key: str, value: dict) -> None:
        """Replace one entry, keeping the others; atomic."""
        entries = self.load()
        entries[key] = value
        payload = {"format": FORMAT, "version": VERSION, "sha256": _digest(entries), "entries": entries}
        folder = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(folder, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=".learning-", suffix=".tmp", dir=folder)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                json.dump(payload, fh)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
