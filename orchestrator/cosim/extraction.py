"""The extraction cache: each FMU archive extracted once per content, shared by all processes."""
from __future__ import annotations

import atexit
import compileall
import contextlib
import hashlib
import os
import shutil
import stat
import tempfile
import threading
import time
from pathlib import Path

from .archive import safe_extract

_COMPLETE = ".auvcosim-extracted"     # marker written last into a complete extraction (holds the digest)
CACHE_MAX_AGE_S = 7 * 24 * 3600         # an extraction no run has used for this long is removed


class _ExtractedFMUs:
    """FMU archives extracted once per machine and user, by content (SHA-256), into
    ``$TMPDIR/auvcosim-fmu-cache-<uid>/<stem>-<digest>/``, shared by every process.

    Extracting five FMUs and removing them again took ~0.25 s per run -- more than a whole 400 s
    mission in-process. With one folder per content, a run extracts nothing that any process has
    extracted before, and the FMUs' Python code is compiled once: Python keeps the bytecode next to
    it (compiling the five FMUs' embedded sources cost each new process ~0.1 s; :func:`_precompile`
    does it at extraction, so it also holds where bytecode writing is switched off). An archive is
    extracted into a private ``.partial`` folder that gets the marker file last and is then renamed
    into place (atomic: a concurrent process either sees a complete folder or none; the loser of a
    race removes its copy). Folders no run has used for :data:`CACHE_MAX_AGE_S` are removed by the
    next process that extracts something, as are unfinished ``.partial`` folders older than an hour
    and the per-process folders of the earlier layout whose process has ended. FMUs must not write
    into their extracted folder (FMI: the resources are read-only for the FMU); the bytecode cache
    is Python's own, written atomically.

    This used to break runs in spawned workers, until the cause was found: pythonfmu puts every
    instantiated FMU's ``resources`` folder at the front of sys.path, a long-lived folder keeps it
    importable there, spawned children inherit that sys.path, and a plain pythonfmu FMU's copy of
    ``pythonfmu`` then shadowed the installed one (a worker found every FMU stale and rebuilt them
    under the running co-simulations). :func:`fmu_paths_last` and the build's own check stop it."""

    def __init__(self):
        self._lock = threading.Lock()
        self._pid = None
        self._swept = False
        self._private = None
        self._dirs: dict = {}
        self._digests: dict = {}     # (path, size, mtime, ctime, inode) -> sha256 of the archive

    def root(self) -> Path:
        """The shared cache folder, if it is this user's own (not a link, owned by us, mode 0700);
        otherwise -- e.g. another user created that name in a shared /tmp -- a private folder for this
        process, removed at exit."""
        uid = os.getuid() if hasattr(os, "getuid") else 0
        parent = Path(tempfile.gettempdir()) / f"auvcosim-fmu-cache-{uid}"
        try:
            parent.mkdir(mode=0o700, exist_ok=True)
            st = os.lstat(parent)
            if stat.S_ISDIR(st.st_mode) and (not hasattr(os, "getuid") or st.st_uid == uid) and not st.st_mode & 0o077:
                return parent
        except OSError:
            pass
        if self._private is None or self._private[0] != os.getpid():
            private = Path(tempfile.mkdtemp(prefix="auvcosim-fmu-cache-private-"))
            atexit.register(shutil.rmtree, str(private), True)
            self._private = (os.getpid(), private)
        return self._private[1]

    def folder(self, fmu_path) -> Path:
        src = Path(fmu_path).resolve()
        digest = self._digest(src)
        with self._lock:
            if self._pid != os.getpid():   # a forked child re-checks what it inherited
                self._pid, self._dirs, self._swept = os.getpid(), {}, False
            folder = self._dirs.get(digest)
            if folder is not None and _touch(folder / _COMPLETE):
                return folder                    # (the touch records the use for the sweep)
            parent = self.root()
            if not self._swept:
                self._swept = True
                _sweep_cache(parent)
            folder = parent / f"{src.stem}-{digest[:24]}"
            marker = folder / _COMPLETE
            if not _is_complete(marker, digest):
                self._extract(src, digest, parent, folder)
            _touch(marker)                       # last use, for the sweep
            self._dirs[digest] = folder
            return folder

    def _digest(self, src: Path) -> str:
        """SHA-256 of the archive, computed once per process and file version (hashing the five FMUs cost
        ~0.5 ms each per run): kept under the path, size, modification and change times and inode of the
        file, so a rebuilt or replaced FMU is hashed again."""
        st = src.stat()
        key = (str(src), st.st_size, st.st_mtime_ns, st.st_ctime_ns, st.st_ino)
        digest = self._digests.get(key)
        if digest is None:
            digest = hashlib.sha256(src.read_bytes()).hexdigest()
            with self._lock:
                if len(self._digests) > 256:
                    self._digests.clear()
                self._digests[key] = digest
        return digest

    @staticmethod
    def _extract(src: Path, digest: str, parent: Path, folder: Path) -> None:
        partial = Path(tempfile.mkdtemp(prefix=f".{folder.name}.partial-", dir=parent))
        try:
            safe_extract(src, partial)
            _precompile(partial)
            (partial / _COMPLETE).write_text(digest)
            for _ in range(3):
                try:
                    os.rename(partial, folder)
                    return
                except OSError:
                    if _is_complete(folder / _COMPLETE, digest):
                        return                  # another process finished the same extraction first
                # a damaged folder (no or wrong marker): move it aside under a unique name first, so
                # a concurrent repair that just installed a complete copy is never deleted
                aside = Path(tempfile.mkdtemp(prefix=f".{folder.name}.damaged-", dir=parent))
                try:
                    os.rename(folder, aside / "x")
                except OSError:
                    pass
                shutil.rmtree(aside, ignore_errors=True)
            raise OSError(f"could not install the extraction of {src} at {folder}")
        finally:
            shutil.rmtree(partial, ignore_errors=True)


def _precompile(folder: Path) -> None:
    """Compile the Python sources of an extracted FMU into its ``__pycache__`` folders, once.

    Every process that loads a pythonfmu FMU imports its sources; compiling the five FMUs' embedded
    packages cost each new process ~0.1 s (a sweep worker, every CLI run). Python writes that
    bytecode itself unless PYTHONDONTWRITEBYTECODE / -B is set (as on this project's machines and in
    every spawned worker of such a process); it reads it in either case. The cache folder is this
    module's own, not a source tree, so it is compiled here regardless. Errors are left to the
    import, which reports them where they matter."""
    resources = folder / "resources"
    if resources.is_dir():
        try:
            compileall.compile_dir(str(resources), quiet=2, workers=1)
        except Exception:  # noqa: BLE001 -- an optimisation only
            pass


def _touch(marker: Path) -> bool:
    """Set the marker's time to now; False if it is gone."""
    try:
        os.utime(marker)
        return True
    except OSError:
        return False


def _is_complete(marker: Path, digest: str) -> bool:
    try:
        return marker.read_text() == digest
    except OSError:
        return False


def _sweep_cache(parent: Path) -> None:
    """Remove extractions unused for CACHE_MAX_AGE_S, ``.partial`` folders older than an hour and the
    per-process folders (``<pid>-*``, the earlier layout) of processes that no longer run."""
    now = time.time()
    for child in parent.iterdir():
        name = child.name
        try:
            marker = child / _COMPLETE
            if marker.exists():                           # an extraction (whatever its name)
                if now - marker.stat().st_mtime > CACHE_MAX_AGE_S:
                    shutil.rmtree(child, ignore_errors=True)
            elif name.startswith(".") and (".partial-" in name or ".damaged-" in name):
                if now - child.stat().st_mtime > 3600:
                    shutil.rmtree(child, ignore_errors=True)
            elif name.split("-", 1)[0].isdigit():         # the earlier per-process layout
                try:
                    os.kill(int(name.split("-", 1)[0]), 0)
                except ProcessLookupError:
                    shutil.rmtree(child, ignore_errors=True)
        except (OSError, ValueError):
            continue


EXTRACTED = _ExtractedFMUs()   # the process's view of the shared cache
_REUSE = [True]


def reusing_extractions() -> bool:
    """Whether runs without a workdir use the shared cache now (see :func:`reuse_extractions`)."""
    return _REUSE[0]


@contextlib.contextmanager
def reuse_extractions(on: bool = True):
    """Whether :class:`CoSimulation` without ``workdir`` uses the extraction shared by content (see
    :class:`_ExtractedFMUs`; the default) or, with ``on=False``, extracts into a fresh temporary
    folder per run that is removed afterwards (nothing of the run stays on disk)."""
    old = _REUSE[0]
    _REUSE[0] = bool(on)
    try:
        yield
    finally:
        _REUSE[0] = old
