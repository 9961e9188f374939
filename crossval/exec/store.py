"""The result store a long study resumes from: an append-only JSON-lines file, one record per finished drop (or
chunk of samples), locked against a second run on it.

- opened without blocking (a FIFO, device or folder named as the store is refused in one line, never read);
- locked with an ``flock`` on the store itself (:func:`crossval.io.lock_nowait`), taken without waiting and held
  until :meth:`JsonlStore.close` or the process's end, so a killed run leaves no stale lock and no lock file; a
  second run on the same store is refused at once, since it would repeat the first one's work. Where locks are
  unavailable it runs unlocked, with a warning;
- read once, under the lock; a torn last line is closed with a newline so it cannot swallow the next record;
- each :meth:`JsonlStore.append` is one ``write``; a failed one (disk full, ``ulimit -f``) is cut back, so no
  torn record stays behind, and raises :class:`~crossval.io.OutputFailure` saying what is kept.

Which lines are records, and which of them a run may reuse, is the study's to say (it knows what its records
hold and what computed them).
"""

from __future__ import annotations

import errno
import json
import os
import stat
from pathlib import Path
from typing import Sequence

from ..errors import CrossvalError
from ..io import Busy, OutputFailure, lock_nowait


def decode(line: bytes):
    """A store line as JSON, or None where it is torn, not UTF-8 or not JSON."""
    try:
        return json.loads(line)
    except (ValueError, RecursionError):
        return None


class JsonlStore:
    """The store at ``path`` (None: no file; nothing is read or kept). ``busy``: the refusal when another run
    holds the lock (after ``--store PATH: ``); ``runs``: what two of at once must not be done on it (for the
    warning where it cannot be locked)."""

    def __init__(self, path, busy: str, runs: str):
        self.path = Path(path) if path else None
        self.fd: int | None = None
        self.data = b""
        if self.path is None:
            return
        if self.path.exists() and not self.path.is_file():  # a FIFO's open or read would block forever
            raise CrossvalError(f"--store {self.path}: not a regular file; give a new or a store file")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            flags = os.O_RDWR | os.O_APPEND | os.O_CREAT | getattr(os, "O_CLOEXEC", 0)
            self.fd = os.open(self.path, flags | getattr(os, "O_NONBLOCK", 0), 0o666)  # the umask applies
        except OSError as exc:
            raise CrossvalError(f"--store {self.path}: cannot open it ({exc.strerror or exc}); "
                                "choose another file") from None
        try:
            if not stat.S_ISREG(os.fstat(self.fd).st_mode):  # swapped in since the check
                raise CrossvalError(f"--store {self.path}: not a regular file; give a new or a store file")
            os.set_blocking(self.fd, True)
            try:
                lock_nowait(self.fd, f"warning: --store {self.path}: cannot lock it ({{reason}}); do not run two "
                                     f"{runs} on it at once")
            except Busy:
                raise CrossvalError(f"--store {self.path}: {busy}") from None
            with open(self.fd, "rb", closefd=False) as handle:  # read what the lock now protects
                handle.seek(0)
                self.data = handle.read()
        except BaseException:
            self.close()
            raise

    @property
    def lines(self) -> list[bytes]:
        """The store's non-blank lines as read when it was opened."""
        return [line for line in self.data.split(b"\n") if line.strip()]

    def end_torn_line(self) -> None:
        """Close a torn last line with a newline (call once the caller has decided the file is a store)."""
        if self.fd is not None and self.data and not self.data.endswith(b"\n"):
            self._write(b"\n", "a line end", "the records stored")

    def append(self, records: Sequence[dict], what: str, kept: str) -> None:
        """Add ``records`` in one write (``what`` and ``kept`` word the failure: "cannot add {what} ...; {kept}
        are kept")."""
        if self.fd is not None and records:
            data = "".join(json.dumps(r, sort_keys=True, allow_nan=True) + "\n" for r in records).encode("utf-8")
            self._write(data, what, kept)

    def _write(self, data: bytes, what: str, kept: str) -> None:
        size = os.fstat(self.fd).st_size
        try:
            view = memoryview(data)
            while view:
                view = view[os.write(self.fd, view):]
        except OSError as exc:
            try:
                os.ftruncate(self.fd, size)  # no partial record left behind
            except OSError:
                pass
            hint = "free some space, then " if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG) else ""
            raise OutputFailure(f"--store {self.path}: cannot add {what} ({exc.strerror or exc}); {kept} are kept: "
                                f"{hint}rerun the same command to resume the rest") from None

    def close(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # releases the lock
            self.fd = None

    def __enter__(self) -> "JsonlStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
