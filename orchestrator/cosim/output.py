"""Safe result output: checked before a run, locked while it runs, published only when complete.

* :func:`check_target` -- the output folder (or file) is usable *before* anything runs: not an
  existing file where a folder is wanted (or the reverse), creatable, writable, and with room for the
  estimated size. Problems are a :class:`ConfigurationError` (bad input).
* :class:`OutputDir` -- a context manager over one output folder: it takes an exclusive,
  non-blocking ``fcntl.flock`` on ``.auv-cosim.lock`` in it (a second run into the same folder is
  refused at once, naming the holder's pid; the lock goes with the process, however it ends), gives
  a private staging folder inside the target, and :meth:`OutputDir.commit` moves every staged file
  into place with ``os.replace`` after flushing it to disk. A failure while staging (a full disk, a
  quota, an I/O error) removes the staging folder and leaves the previous results untouched: an
  :class:`OutputError` says which file could not be written and why.

Each file is replaced atomically; with the lock, two runs into one folder cannot interleave.
"""
from __future__ import annotations

import errno
import os
import shutil
import tempfile
from pathlib import Path

from .errors import ConfigurationError, OutputError

LOCK_NAME = ".auv-cosim.lock"


def _free_bytes(folder: Path) -> int | None:
    try:
        st = os.statvfs(folder)
    except (OSError, AttributeError):
        return None
    return st.f_bavail * st.f_frsize


def _existing_parent(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_target(path, kind: str = "dir", need_bytes: int = 0, option: str = "--out") -> Path:
    """Check that ``path`` can take the results (``kind`` 'dir': a folder, 'file': a file) before a run.

    Raises ConfigurationError naming the option, the path and the reason."""
    path = Path(path)
    problems = []
    if kind == "dir" and path.exists() and not path.is_dir():
        problems.append(f"{option} {str(path)!r} is an existing file, not a folder")
    elif kind == "file" and path.is_dir():
        problems.append(f"{option} {str(path)!r} is a folder; give the file to write")
    else:
        folder = path if kind == "dir" else path.parent
        base = _existing_parent(folder)
        if not base.is_dir():
            problems.append(f"{option} {str(path)!r}: {str(base)!r} is a file, so the folder cannot be created")
        elif not os.access(base, os.W_OK | os.X_OK):
            problems.append(f"{option} {str(path)!r}: {str(base)!r} is not writable")
        elif kind == "file" and path.exists() and not os.access(path, os.W_OK):
            problems.append(f"{option} {str(path)!r} exists and is not writable")
        elif need_bytes:
            free = _free_bytes(base)
            if free is not None and free < need_bytes:
                problems.append(f"{option} {str(path)!r}: {free / 1e6:.3g} MB free on that file system, the "
                                f"results need about {need_bytes / 1e6:.3g} MB")
    if problems:
        raise ConfigurationError(problems, "output")
    return path


class OutputDir:
    """Exclusive use of one output folder; files are staged, then published together by :meth:`commit`.

    ``with OutputDir(path) as out: out.stage("results.csv") -> a path to write; out.commit()``.
    Leaving the block without commit (an exception, an interrupt before the write) discards what was
    staged; the folder's previous files stay as they were."""

    def __init__(self, path, need_bytes: int = 0, option: str = "--out"):
        self.path = check_target(path, "dir", need_bytes, option)
        self.option = option
        self._lock_fd = None
        self._staging: Path | None = None
        self._staged: list = []

    def __enter__(self) -> "OutputDir":
        import fcntl

        try:
            self.path.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ConfigurationError(f"{self.option} {str(self.path)!r}: {exc.strerror}", "output") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise ConfigurationError(f"{self.option} {str(self.path)!r} is in use by another auv-cosim run "
                                         f"(pid {holder}); wait for it or choose another folder", "output") from None
            raise ConfigurationError(f"{self.option} {str(self.path)!r}: cannot lock: {exc.strerror}", "output") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._lock_fd = fd
        return self

    def stage(self, name: str) -> Path:
        """A path in the private staging folder under which to write the future ``self.path / name``."""
        self._staged.append(name)
        return self.staging_folder() / name

    def staging_folder(self) -> Path:
        """The private staging folder (created on first use); every file written there is published by
        :meth:`commit` under its name."""
        if self._staging is None:
            try:
                self._staging = Path(tempfile.mkdtemp(prefix=".auv-cosim-staging-", dir=self.path))
            except OSError as exc:
                raise OutputError(f"could not write into {str(self.path)!r}: {exc.strerror}") from None
        return self._staging

    def commit(self) -> list[Path]:
        """Flush every staged file to disk, then move them into place; returns the final paths."""
        out = []
        if self._staging is None:
            return out
        self._staged = sorted(set(self._staged) | {p.name for p in self._staging.iterdir()})
        try:
            for name in self._staged:
                src = self._staging / name
                if not src.exists():
                    continue
                with open(src, "rb+") as fh:
                    os.fsync(fh.fileno())
                out.append(self.path / name)
        except OSError as exc:
            self._discard()
            raise OutputError(f"could not write {str(self.path / name)!r}: {exc.strerror}; the folder's previous "
                              "results are unchanged") from None
        for name in self._staged:
            src = self._staging / name
            if src.exists():
                os.replace(src, self.path / name)
        try:
            fd = os.open(self.path, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError:
            pass
        self._discard()
        return out

    def _discard(self) -> None:
        if self._staging is not None:
            shutil.rmtree(self._staging, ignore_errors=True)
            self._staging = None
        self._staged = []

    def __exit__(self, exc_type, exc, tb):
        self._discard()
        if self._lock_fd is not None:
            os.close(self._lock_fd)       # releases the flock
            self._lock_fd = None
        return False

    def write(self, name: str, produce) -> None:
        """Stage ``name``: ``produce(path)`` writes it (a failure is an OutputError; nothing is published)."""
        path = self.stage(name)
        try:
            produce(path)
        except OSError as exc:
            self._discard()
            raise OutputError(f"could not write {str(self.path / name)!r}: {exc.strerror or exc}; "
                              "the folder's previous results are unchanged") from None


def publish_file(path, produce, option: str = "--out") -> Path:
    """Write one file atomically: ``produce(tmp_path)`` writes a staged copy next to ``path`` (same
    file system, same suffix), which is flushed and renamed onto ``path``. On failure the previous
    ``path`` is unchanged and OutputError names the reason."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    try:
        produce(Path(tmp))
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"could not write {str(path)!r}: {exc.strerror or exc}; "
                          f"the previous {path.name} (if any) is unchanged") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
