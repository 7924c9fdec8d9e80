"""Learnt corrections on disk: one JSON file, versioned, authenticated, written atomically.

Entries are keyed by mission and learner settings (order, model). A save writes a temporary file
in the same directory, flushes and fsyncs it, then renames it over the old one, so a crash leaves
either the old or the new file, never a torn one; temporary files a killed save left behind are
removed when the store is opened. The entries carry an HMAC-SHA256 under a local key,
``<file>.key`` (32 random bytes, mode 0600, made on the first save): a checksum anyone can
recompute would let an edited file be flown, and these numbers steer the vehicle. A file that
cannot be read, has another format or version, or fails its HMAC raises
:class:`CorruptStoreError`; it is never silently used or overwritten.
"""

from __future__ import annotations

import glob
import hashlib
import hmac
import json
import logging
import os
import stat

from ..files import write_atomically

FORMAT, VERSION = "skylap-learning", 2  #: version 1 had a plain SHA-256, which authenticates nothing
TEMP_PREFIX = ".learning-"

log = logging.getLogger("skylap.store")


class CorruptStoreError(ValueError):
    """The learning file exists but cannot be trusted; the message says why."""


def _digest(key: bytes, entries: dict) -> str:
    return hmac.new(key, json.dumps(entries, sort_keys=True).encode(), hashlib.sha256).hexdigest()


class LearningStore:
    def __init__(self, path: str):
        self.path = path
        self.key_path = f"{path}.key"
        self._remove_orphans()

    def _remove_orphans(self) -> None:
        folder = os.path.dirname(os.path.abspath(self.path))
        for orphan in glob.glob(os.path.join(folder, f"{TEMP_PREFIX}*.tmp")):
            try:
                os.unlink(orphan)
                log.info("removed %s, left by an interrupted save", orphan)
            except OSError:
                pass

    def _key(self, create: bool) -> bytes:
        if not os.path.exists(self.key_path):
            if not create:
                raise CorruptStoreError(f"{self.path}: its key {self.key_path} is missing, so it "
                                        f"cannot be authenticated")
            fd = os.open(self.key_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "wb") as fh:
                fh.write(os.urandom(32))
        info = os.stat(self.key_path)
        if info.st_mode & (stat.S_IRWXG | stat.S_IRWXO):
            raise CorruptStoreError(f"{self.key_path} is accessible by others (mode "
                                    f"{stat.S_IMODE(info.st_mode):o}); chmod 600 it")
        with open(self.key_path, "rb") as fh:
            key = fh.read()
        if len(key) != 32:
            raise CorruptStoreError(f"{self.key_path} must hold 32 bytes")
        return key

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
        if not isinstance(entries, dict) or not isinstance(data.get("hmac"), str) or not \
                hmac.compare_digest(data["hmac"], _digest(self._key(create=False), entries)):
            raise CorruptStoreError(f"{self.path}: authentication failed (edited, truncated, or "
                                    f"written with another key)")
        return entries

    def get(self, key: str) -> dict | None:
        return self.load().get(key)

    def put(self, key: str, value: dict) -> None:
        """Replace one entry, keeping the others; atomic."""
        entries = self.load()
        entries[key] = value
        payload = {"format": FORMAT, "version": VERSION, "hmac": _digest(self._key(create=True), entries),
                   "entries": entries}
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        write_atomically(self.path, json.dumps(payload), TEMP_PREFIX)
