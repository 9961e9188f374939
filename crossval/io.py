"""File output: nothing already written is lost or half-written, and a bad output location is refused up front.

* :func:`check_writable` looks at an output location *before* anything is computed (the command line calls it
  for ``--csv``, ``--store``, ``--reports``): a folder given for a file, a path inside a file, a folder that
  cannot be created or written (read-only, ``/proc``, permissions) is a :class:`~crossval.errors.CrossvalError`
  (one line naming the option and the fix; exit 2).
* :func:`atomic_write_bytes` / :func:`atomic_write_text` write through a temporary file in the same folder, fsync
  and an atomic rename: a reader sees the old file or the new one, never a part. A failure *during* the run
  (disk full, quota, the folder removed) is an :class:`OutputFailure` saying what was kept (the command line
  prints it as one line, exit 1).
"""

from __future__ import annotations

import errno
import os
import stat
import tempfile
from pathlib import Path

from .errors import CrossvalError


class OutputFailure(Exception):
    """Writing an output failed during the run (e.g. ENOSPC); the message says what was kept. CLI: one line, exit 1.

    Not a :class:`CrossvalError`: the input was fine and the location was checked, the machine failed afterwards.
    """


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc) or type(exc).__name__


def _as_text(path, what: str) -> str:
    try:
        text = os.fspath(path)
    except TypeError:
        raise CrossvalError(f"{what}: expected a path, got {path!r}") from None
    if isinstance(text, bytes):
        text = os.fsdecode(text)
    if not text:
        raise CrossvalError(f"{what}: empty path; give a file name")
    if "\0" in text:
        raise CrossvalError(f"{what} {text!r}: the path contains a NUL character")
    return text


def _existing_ancestor(folder: Path, what: str, shown: str) -> Path:
    """The nearest existing ancestor of ``folder`` (``folder`` itself if it exists); it must be a folder."""
    node = folder
    while True:
        try:
            info = os.stat(node)
        except (FileNotFoundError, NotADirectoryError):
            if node.parent == node:
                raise CrossvalError(f"{what} {shown}: no existing folder above it") from None
            node = node.parent
            continue
        except OSError as exc:
            raise CrossvalError(f"{what} {shown}: cannot look at {node}: {_reason(exc)}; choose another path") from None
        if not stat.S_ISDIR(info.st_mode):
            raise CrossvalError(f"{what} {shown}: {node} is a file, not a folder; choose a path in a folder")
        return node


def _probe(folder: Path, create: bool, what: str, shown: str) -> None:
    """Create (and remove) a temporary file in ``folder``, or a temporary folder in it when ``create``."""
    try:
        if create:
            os.rmdir(tempfile.mkdtemp(dir=folder, prefix=".crossval-probe-"))
        else:
            fd, tmp = tempfile.mkstemp(dir=folder, prefix=".crossval-probe-")
            os.close(fd)
            os.unlink(tmp)
    except OSError as exc:
        action = "create a folder" if create else "create a file"
        raise CrossvalError(f"{what} {shown}: cannot {action} in {folder} ({_reason(exc)}); "
                            "choose a writable location") from None


#: kernel pseudo-file systems: a path in them is never a place for results
_PSEUDO_ROOTS = ("/proc", "/sys")


def _kind_of(mode: int) -> str:
    for test, name in ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "not a regular file"


def _file_size_limit() -> int | None:
    """The soft ``ulimit -f`` in bytes, or None where there is none."""
    try:
        import resource
    except ImportError:  # not POSIX
        return None
    soft, _ = resource.getrlimit(resource.RLIMIT_FSIZE)
    return None if soft == resource.RLIM_INFINITY or soft < 0 else int(soft)


def _refuse_pseudo(target: Path, what: str, shown: str) -> None:
    real = os.path.realpath(target)
    if any(real == root or real.startswith(root + os.sep) for root in _PSEUDO_ROOTS):
        raise CrossvalError(f"{what} {shown}: is in the kernel's {real.split(os.sep)[1]} pseudo-file system, no "
                            "place for results; choose a path on a disk")


def check_writable(path, what: str, kind: str = "file", size: int = 0) -> Path:
    """Refuse an output location that cannot be written, before any computation; return it as a Path.

    Parameters
    ----------
    path : path-like
        The output location.
    what : str
        The option that named it (``"--csv"``): the message starts with it.
    kind : "file", "append" or "folder"
        ``file``: replaced atomically (its folder must accept a new file); ``append``: opened for appending
        (also the file itself must be writable); ``folder``: files are created inside it (it may not exist yet).

    size : int
        ``file`` / ``append``: an estimate of the bytes the run adds; refused if the file would pass the file size
        limit (``ulimit -f``) with them (an existing file already at the limit is refused whatever ``size``).

    A file to write must be a regular file or not exist yet: a FIFO would block the run forever, a device
    (``/dev/full``, ``/dev/zero``) is no file to keep or resume from, and an atomic replace would swap the device
    node itself for a file. A path under ``/proc`` or ``/sys`` and a read-only file (no write permission bit, so
    refused even for root) are refused too.

    Raises
    ------
    CrossvalError
        One line naming the option, what is wrong and the fix. Nothing is left behind by the check.
    """
    if kind not in ("file", "append", "folder"):
        raise ValueError(f"kind: expected 'file', 'append' or 'folder', got {kind!r}")
    shown = _as_text(path, what)
    target = Path(os.path.abspath(shown))
    try:
        info = os.stat(target)
    except (FileNotFoundError, NotADirectoryError):
        info = None
    except OSError as exc:
        raise CrossvalError(f"{what} {shown}: {_reason(exc)}; choose another path") from None
    if info is not None:
        _refuse_pseudo(target, what, shown)  # an existing /proc file: named as such, not as read-only or a device
        is_dir = stat.S_ISDIR(info.st_mode)
        if kind == "folder" and not is_dir:
            raise CrossvalError(f"{what} {shown}: is a file, not a folder; give a folder (it is created if missing)")
        if kind != "folder" and is_dir:
            raise CrossvalError(f"{what} {shown}: is a folder; give a file name, e.g. {os.path.join(shown, 'out')}")
        if kind != "folder" and not is_dir and not stat.S_ISREG(info.st_mode):
            raise CrossvalError(f"{what} {shown}: is {_kind_of(info.st_mode)}, not a regular file; give a file "
                                "name (a new one, or a file written before)")
        if kind != "folder" and not is_dir and not info.st_mode & 0o222:
            raise CrossvalError(f"{what} {shown}: the file is read-only; make it writable (chmod u+w) or give "
                                "another file")
    folder = target if kind == "folder" else target.parent
    holder = _existing_ancestor(folder, what, shown)
    _probe(holder, create=holder != folder, what=what, shown=shown)
    _refuse_pseudo(target, what, shown)
    limit = _file_size_limit() if kind != "folder" else None
    if limit is not None:
        present = info.st_size if info is not None and kind == "append" else 0
        if present >= limit or present + max(0, int(size)) > limit:
            grown = f" (it is {present} bytes)" if present else ""
            need = f", and this run adds ~{int(size)} bytes" if size else ""
            raise CrossvalError(f"{what} {shown}: the file size limit (ulimit -f) is {limit} bytes{grown}{need}; "
                                "raise the limit (ulimit -f unlimited) or give another file")
    if kind == "append" and info is not None:
        try:
            os.close(os.open(target, os.O_WRONLY | os.O_APPEND | getattr(os, "O_CLOEXEC", 0)))
        except OSError as exc:
            raise CrossvalError(f"{what} {shown}: cannot append to it ({_reason(exc)}); choose another file") from None
    return target


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder, fsync and an atomic rename.

    The file gets the mode a plain ``open(path, "w")`` would (0666 less the umask), not mkstemp's 0600. On an
    OS error (disk full, read-only, folder gone) the temporary file is removed, a previous ``path`` is left as it
    was, and :class:`OutputFailure` is raised with one line saying so.
    """
    path = Path(path)
    existed, tmp = False, None
    try:
        existed = os.path.lexists(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        with os.fdopen(fd, "wb") as handle:
            handle.write(data)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        kept = f"the previous {path.name} is unchanged" if existed else f"{path.name} was not created"
        hint = "; free some space and run again" if exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG) else ""
        raise OutputFailure(f"cannot write {path}: {_reason(exc)}; {kept}{hint}") from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


# ---------------------------------------------------------------------------------------------- caches
def trusted(path: Path) -> bool:
    """Owned by this user and writable by nobody else (a cached library or its folder)."""
    try:
        info = path.stat()
    except OSError:
        return False
    return info.st_uid == os.getuid() and not info.st_mode & 0o022


def safe_folder(folder: Path) -> bool:
    """``folder`` (symbolic links followed) is this user's and writable by nobody else, and so is the way to it:
    every parent owned by this user or root and writable by nobody else, unless sticky (``/tmp``: another user may
    add entries there but not rename or replace this user's)."""
    try:
        real = folder.resolve(strict=True)
    except OSError:
        return False
    if not trusted(real):
        return False
    for parent in real.parents:
        try:
            info = parent.stat()
        except OSError:
            return False
        if info.st_uid not in (os.getuid(), 0) or (info.st_mode & 0o022 and not info.st_mode & stat.S_ISVTX):
            return False
    return True


def user_cache_folder() -> Path | None:
    """The per-user cache folder (``$XDG_CACHE_HOME/crossval``, an absolute ``XDG_CACHE_HOME`` only, as the XDG
    spec asks; else ``~/.cache/crossval``), made with mode 0700, or None where it cannot be made or trusted
    (:func:`safe_folder`): a cache then holds nothing (the compiled MuJoCo callback is built in a private temporary
    folder per process, the result cache is off)."""
    base = os.environ.get("XDG_CACHE_HOME", "")
    root = Path(base) if base and os.path.isabs(base) else Path.home() / ".cache"
    folder = root / "crossval"
    try:
        folder.mkdir(mode=0o700, parents=True, exist_ok=True)
        if folder.stat().st_uid == os.getuid():
            os.chmod(folder, 0o700)
    except OSError:
        return None
    return folder if safe_folder(folder) else None


# ---------------------------------------------------------------------------------------------- locks

class Busy(Exception):
    """:func:`lock_nowait`: another process holds a conflicting lock on the file."""


def lock_nowait(fd: int, warning: str, shared: bool = False) -> bool:
    """An ``flock`` on the open file ``fd``, taken without waiting; True when it is held (closing ``fd`` releases
    it, and so does the death of the process: a killed run never leaves a stale lock).

    Raises :class:`Busy` when another process holds a conflicting lock. Where locks are unavailable (no ``fcntl``
    on Windows; ENOLCK or EOPNOTSUPP on some network file systems) ``warning`` is logged (one line on stderr,
    ``{reason}`` replaced by why) and False returned: the caller runs unlocked. Used by the sweep and
    reliability stores and the reports folder.
    """
    from .runtime import log

    try:
        import fcntl
    except ImportError:  # no advisory locks here
        log(warning.replace("{reason}", "no file locks on this system"))
        return False
    try:
        fcntl.flock(fd, (fcntl.LOCK_SH if shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
    except BlockingIOError:
        raise Busy() from None
    except OSError as exc:
        log(warning.replace("{reason}", _reason(exc)))
        return False
    return True


#: the lock file of a folder a run writes into (``all --reports DIR``): holds the pid of the run that holds it
LOCK_NAME = ".crossval.lock"


def _holder(fd: int) -> str:
    try:
        text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
    except OSError:
        return "?"
    return text if text.isdigit() else "?"


class FolderLock:
    """An exclusive, non-blocking lock on a folder for a whole run: ``flock`` on ``FOLDER/.crossval.lock``
    (created if missing, opened ``O_CLOEXEC`` so no child process inherits it), with this process's pid written
    into it for the message a refused second run gets. The file stays; the lock goes with the process (closed or
    killed), so it is never stale. Use as a context manager or :meth:`acquire` / :meth:`release`.

    ``busy``: the :class:`CrossvalError` message when another process holds it, ``{pid}`` replaced by the
    holder's pid (``?`` if it has not written it yet). ``what``: the option naming the folder, for the warning
    when it cannot be locked (the run goes on unlocked) and the error when the lock file cannot be opened.
    """

    def __init__(self, folder, what: str, busy: str):
        self.folder, self.what, self.busy = Path(folder), what, busy
        self.path = self.folder / LOCK_NAME
        self.fd: int | None = None

    def acquire(self) -> "FolderLock":
        if self.fd is not None:
            return self
        flags = os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0) | getattr(os, "O_NOFOLLOW", 0) \
            | getattr(os, "O_NONBLOCK", 0)  # a FIFO put there must not block the open
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, flags, 0o666)
        except OSError as exc:
            raise CrossvalError(f"{self.what} {self.folder}: cannot open its lock file {self.path.name} "
                                f"({_reason(exc)}); remove it or choose another folder") from None
        try:
            if not stat.S_ISREG(os.fstat(fd).st_mode):
                raise CrossvalError(f"{self.what} {self.folder}: {self.path.name} is not a regular file; remove "
                                    "it or choose another folder")
            os.set_blocking(fd, True)
            try:
                locked = lock_nowait(fd, f"warning: {self.what} {self.folder}: cannot lock it ({{reason}}); do not "
                                         "run two of these on it at once")
            except Busy:
                raise CrossvalError(self.busy.replace("{pid}", _holder(fd))) from None
            if locked:
                try:
                    os.ftruncate(fd, 0)
                    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
                except OSError:  # the pid is for the message only
                    pass
        except BaseException:
            os.close(fd)
            raise
        self.fd = fd
        return self

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)  # releases the lock (the pid stays: only a holder's pid is ever read)
            self.fd = None

    def __enter__(self) -> "FolderLock":
        return self.acquire()

    def __exit__(self, *exc) -> None:
        self.release()
