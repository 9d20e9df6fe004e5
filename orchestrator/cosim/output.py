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

* :class:`OutputFile` -- the same for one file (``sweep --out x.csv``, ``export-ssp``, ``export-fmu``,
  ``mission --json``): checked first, locked (``.<name>.auv-cosim.lock`` beside it, removed at the end),
  written under a staged name and renamed into place by :meth:`OutputFile.publish`.

Each file is replaced atomically; with the lock, two runs into one folder cannot interleave. Every
file published here gets the mode the umask gives (0644 under umask 022), however it was staged, and
no message ever names a staged (temporary) path. The checks refuse an output that is one of the
command's input files (``export-ssp mine.toml`` with OUT forgotten must not replace the scenario).

A run killed by SIGKILL cannot remove its staging folder: every private folder is named
``<prefix><pid>-<random>`` (:func:`private_folder`) and the next run that makes one beside it removes
those of processes no longer alive (:func:`remove_stale`); ``interop`` does the same with its private
``$TMPDIR``.
"""
from __future__ import annotations

import errno
import os
import shutil
import tempfile
from pathlib import Path

from .errors import ConfigurationError, OutputError

LOCK_NAME = ".auv-cosim.lock"
#: the name of a staging folder begins so, then the pid of its run
STAGING_PREFIX = ".auv-cosim-staging-"


def process_alive(pid: int) -> bool:
    """Is ``pid`` a live process (a zombie is not: this machine's pid 1 may never reap it)? One that cannot be
    looked at (another user's) counts as alive."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def remove_stale(folder, prefix: str) -> list[Path]:
    """Remove what runs that are no longer alive left in ``folder`` under ``prefix<pid>-...`` (they were
    killed by SIGKILL, or the machine went down); returns what was removed. Entries of live processes,
    and names without a pid, are left alone."""
    removed = []
    try:
        entries = list(Path(folder).glob(prefix + "*"))
    except OSError:
        return removed
    for entry in entries:
        pid = entry.name[len(prefix):].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid() or process_alive(int(pid)):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            try:
                entry.unlink()
            except OSError:
                continue
        removed.append(entry)
    return removed


def private_folder(folder, prefix: str) -> Path:
    """A new private folder ``folder/<prefix><pid>-<random>``, after removing the stale ones of dead runs
    (:func:`remove_stale`)."""
    remove_stale(folder, prefix)
    return Path(tempfile.mkdtemp(prefix=f"{prefix}{os.getpid()}-", dir=folder))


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


def umask_mode(executable: bool = False) -> int:
    """The mode a new file gets under the process's umask (0o644 under umask 022)."""
    mask = os.umask(0)
    os.umask(mask)
    return (0o777 if executable else 0o666) & ~mask


def _can_create_in(folder: Path) -> str | None:
    """None if a file can be created in ``folder`` (tried: a read-only mount, /proc or /sys, and a
    read-only folder for root all pass ``os.access``), else the reason."""
    try:
        fd, probe = tempfile.mkstemp(prefix=".auv-cosim-probe-", dir=folder)
    except OSError as exc:
        return exc.strerror or str(exc)
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError:
        pass
    return None


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def check_target(path, kind: str = "dir", need_bytes: int = 0, option: str = "--out", inputs=()) -> Path:
    """Check that ``path`` can take the results (``kind`` 'dir': a folder, 'file': a file) before a run.

    ``inputs``: the command's input files (a scenario, a sweep file, an FMU); the output may not be one
    of them, nor contain one (a folder output). Raises ConfigurationError naming the option, the path
    and the reason."""
    if path is None or str(path).strip() == "":
        raise ConfigurationError(f"{option} is empty: give the {'folder' if kind == 'dir' else 'file'} to write",
                                 "output")
    path = Path(path)
    problems = []
    for src in inputs:
        if src is None or str(src) == "":
            continue
        if _same_file(path, Path(src)) or Path(os.path.abspath(path)) == Path(os.path.abspath(src)):
            problems.append(f"{option} {str(path)!r} is the input file {str(src)!r}: it would be overwritten "
                            "(give the output as its own argument)")
    if problems:
        raise ConfigurationError(problems, "output")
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
        elif kind == "file" and path.exists() and not path.is_file():
            problems.append(f"{option} {str(path)!r} exists and is not a regular file")
        elif (why := _can_create_in(base)) is not None:
            problems.append(f"{option} {str(path)!r}: {str(base)!r} is not writable ({why})")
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

    def __init__(self, path, need_bytes: int = 0, option: str = "--out", inputs=()):
        self.path = check_target(path, "dir", need_bytes, option, inputs)
        self.option = option
        self._lock_fd = None
        self._staging: Path | None = None
        self._staged: list = []
        self._created = False      # this block made the folder: removed again if it stays empty

    def __enter__(self) -> "OutputDir":
        import fcntl

        try:
            self._created = not self.path.exists()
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
                self._staging = private_folder(self.path, STAGING_PREFIX)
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
            if self._created and [p.name for p in self.path.iterdir()] == [LOCK_NAME]:
                try:                      # refused or stopped before it wrote anything: leave no folder
                    os.unlink(self.path / LOCK_NAME)
                    self.path.rmdir()
                except OSError:
                    pass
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
    """Write one file atomically: ``produce(tmp_path)`` writes a staged copy under the file's own name in
    a private hidden folder next to ``path`` (same file system; a builder that names its content after
    the file, as the FMU Container does, sees the final name), which is flushed, given the umask's mode
    and renamed onto ``path``. On failure the previous ``path`` is unchanged and OutputError names the
    reason (and ``path``, never the staged name)."""
    path = Path(path)
    folder = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        folder = private_folder(path.parent, STAGING_PREFIX)
        tmp = folder / path.name
        produce(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, umask_mode())           # a result is a plain file of this user, whatever made it
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"could not write {str(path)!r}: {exc.strerror or type(exc).__name__}; "
                          f"the previous {path.name} (if any) is unchanged") from None
    finally:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
    return path


class OutputFile:
    """Exclusive use of one output file, checked before any work (see :func:`check_target`):
    ``with OutputFile(path, inputs=(scenario,)) as out: ...; out.publish(produce)``. The lock is
    ``.<name>.auv-cosim.lock`` beside the file (a second command writing the same file is refused at
    once); it is removed when the block ends."""

    def __init__(self, path, option: str = "--out", inputs=(), need_bytes: int = 0):
        self.path = check_target(path, "file", need_bytes, option, inputs)
        self.option = option
        self._lock_fd = None
        self._lock_path = self.path.parent / f".{self.path.name}.auv-cosim.lock"

    def __enter__(self) -> "OutputFile":
        import fcntl

        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self._lock_path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ConfigurationError(f"{self.option} {str(self.path)!r}: {exc.strerror}", "output") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            holder = os.pread(fd, 32, 0).decode("ascii", "replace").strip() or "?"
            os.close(fd)
            raise ConfigurationError(f"{self.option} {str(self.path)!r} is being written by another auv-cosim "
                                     f"command (pid {holder}); wait for it or choose another file", "output") from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self._lock_fd = fd
        return self

    def publish(self, produce) -> Path:
        """``produce(tmp)`` writes the file; it is renamed onto the path (see :func:`publish_file`)."""
        return publish_file(self.path, produce, self.option)

    def __exit__(self, exc_type, exc, tb):
        if self._lock_fd is not None:
            try:
                os.unlink(self._lock_path)     # while held: a waiting command then creates its own
            except OSError:
                pass
            os.close(self._lock_fd)
            self._lock_fd = None
        return False
