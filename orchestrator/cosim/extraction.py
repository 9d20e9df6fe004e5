"""The extraction cache: each FMU archive extracted once per content, shared by all processes.

What is checked before a cached folder is used (:mod:`.extraction_manifest`): once per process and
folder, every file extracted or compiled into it is compared with the manifest written when it was
extracted -- size, mtime and ctime (one ``stat`` each); on any difference, the SHA-256 of every
file. A folder that fails is extracted again. ``auv-cosim cache verify`` hashes every file of every
entry, ``auv-cosim cache clean`` removes them all, ``auv-cosim build-fmus --force`` removes the
entries of the FMUs it builds."""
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
from .extraction_manifest import full_check, make_manifest, quick_check, read_manifest, restamp, write_manifest
from .fmu_paths import safe_name, safe_temp_root

_COMPLETE = ".auvcosim-extracted"     # marker written last into a complete extraction (holds the digest)
_MANIFEST = ".auvcosim-manifest"      # the record of its files, written just before the marker
CACHE_MAX_AGE_S = 7 * 24 * 3600         # an extraction no run has used for this long is removed
SWEEP_INTERVAL_S = 600.0                # the cache is swept by at most one process in this time
_SWEPT = ".auvcosim-swept"              # its modification time: the last sweep's start


class _ExtractedFMUs:
    """FMU archives extracted once per machine and user, by content (SHA-256), into
    ``$TMPDIR/auvcosim-fmu-cache-<uid>/<stem>-<digest>/``, shared by every process (``<stem>`` with
    every character outside ``A-Za-z0-9_.-`` replaced, and an unsafe ``$TMPDIR`` replaced by /tmp:
    see :mod:`.fmu_paths`; the content is verified before use, see the module docstring).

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

    def forget_all(self) -> None:
        """Drop this process's record of verified folders (the next use verifies again)."""
        with self._lock:
            self._dirs = {}

    def root(self) -> Path:
        """The shared cache folder, if it is this user's own (not a link, owned by us, mode 0700);
        otherwise -- e.g. another user created that name in a shared /tmp -- a private folder for this
        process, removed at exit."""
        uid = os.getuid() if hasattr(os, "getuid") else 0
        parent = safe_temp_root() / f"auvcosim-fmu-cache-{uid}"
        try:
            parent.mkdir(mode=0o700, exist_ok=True)
            st = os.lstat(parent)
            if stat.S_ISDIR(st.st_mode) and (not hasattr(os, "getuid") or st.st_uid == uid) and not st.st_mode & 0o077:
                return parent
        except OSError:
            pass
        if self._private is None or self._private[0] != os.getpid():
            private = Path(tempfile.mkdtemp(prefix="auvcosim-fmu-cache-private-", dir=safe_temp_root()))
            atexit.register(shutil.rmtree, str(private), True)
            self._private = (os.getpid(), private)
        return self._private[1]

    def folder(self, fmu_path) -> Path:
        digest = self._digest(fmu_path)
        with self._lock:
            if self._pid != os.getpid():   # a forked child re-checks what it inherited
                self._pid, self._dirs, self._swept = os.getpid(), {}, False
            folder = self._dirs.get(digest)
            if folder is not None and _touch(folder / _COMPLETE):
                return folder                    # (the touch records the use for the sweep)
            src = Path(fmu_path).resolve()
            parent = self.root()
            if not self._swept:
                self._swept = True
                _sweep_cache_due(parent)
            folder = parent / f"{safe_name(src.stem)}-{digest[:24]}"
            if not _verified(folder, digest):
                self._extract(src, digest, parent, folder)
            marker = folder / _COMPLETE
            _touch(marker)                       # last use, for the sweep
            self._dirs[digest] = folder
            return folder

    def _digest(self, fmu_path) -> str:
        """SHA-256 of the archive, computed once per process and file version (hashing the five FMUs cost
        ~0.5 ms each per run): kept under the path as given and the device, inode, size, modification
        and change times of the file it names, so a rebuilt or replaced FMU is hashed again. (Device
        and inode name the file: the path is not resolved, which cost ~30 us per FMU and run.)"""
        st = os.stat(fmu_path)
        key = (os.fspath(fmu_path), st.st_dev, st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)
        digest = self._digests.get(key)
        if digest is None:
            digest = hashlib.sha256(Path(fmu_path).read_bytes()).hexdigest()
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
            write_manifest(partial / _MANIFEST, make_manifest(partial, digest, (_COMPLETE, _MANIFEST)))
            (partial / _COMPLETE).write_text(digest)
            for _ in range(3):
                try:
                    os.rename(partial, folder)
                    return
                except OSError:
                    if _verified(folder, digest):
                        return                  # another process finished the same extraction first
                # a damaged folder (no manifest, or content that differs from it): move it aside under a unique name first, so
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


def _verified(folder: Path, digest: str) -> bool:
    """The folder holds a complete extraction of ``digest`` whose files match its manifest (the quick
    check, then the full one if that differs; a full pass records the files' times anew)."""
    try:
        if (folder / _COMPLETE).read_text() != digest:
            return False
    except OSError:
        return False
    manifest = read_manifest(folder / _MANIFEST, digest)
    if manifest is None:
        return False          # an extraction by an earlier version, without the record: extracted again
    if quick_check(folder, manifest):
        return True
    if full_check(folder, manifest):
        return False
    try:
        write_manifest(folder / _MANIFEST, restamp(folder, manifest))
    except OSError:
        pass
    return True


def cache_entries(root: Path | None = None) -> list[Path]:
    """The extractions in the cache (folders with a marker), sorted by name."""
    root = EXTRACTED.root() if root is None else root
    return sorted(p for p in root.iterdir() if (p / _COMPLETE).exists())


def verify_cache(root: Path | None = None) -> dict:
    """{folder: [damaged or missing files]} for every extraction whose files do not all match their
    manifest by SHA-256 (the full check; an entry without a manifest is listed with ['manifest'])."""
    bad = {}
    for folder in cache_entries(root):
        try:
            digest = (folder / _COMPLETE).read_text()
        except OSError:
            digest = ""
        manifest = read_manifest(folder / _MANIFEST, digest)
        problems = ["no record of its files (an earlier version's extraction)"] if manifest is None \
            else full_check(folder, manifest)
        if problems:
            bad[folder] = problems
    return bad


def clean_cache(root: Path | None = None) -> tuple[int, int]:
    """Remove every extraction (and unfinished copy) from the cache: (folders removed, bytes freed).
    Runs in progress keep the files they have open; do not clean under running co-simulations."""
    root = EXTRACTED.root() if root is None else root
    count = size = 0
    for child in root.iterdir():
        if child.name == _SWEPT:                 # the sweep's time stamp, not an extraction
            child.unlink(missing_ok=True)
            continue
        size += sum(f.stat().st_size for f in child.rglob("*") if f.is_file() and not f.is_symlink())
        _remove(child, root)
        count += 1
    EXTRACTED.forget_all()
    return count, size


def forget(fmu_paths, root: Path | None = None) -> list[Path]:
    """Remove the cache entries of the given FMU files' contents (``build-fmus --force``)."""
    root = EXTRACTED.root() if root is None else root
    removed = []
    for path in fmu_paths:
        try:
            digest = hashlib.sha256(Path(path).read_bytes()).hexdigest()
        except OSError:
            continue
        for folder in root.glob(f"*-{digest[:24]}"):
            _remove(folder, root)
            removed.append(folder)
    EXTRACTED.forget_all()
    return removed


def _remove(folder: Path, root: Path) -> None:
    """Move ``folder`` aside (atomically out of use), then delete it."""
    aside = Path(tempfile.mkdtemp(prefix=".removed-", dir=root))
    try:
        os.rename(folder, aside / "x")
    except OSError:
        pass
    shutil.rmtree(aside, ignore_errors=True)


def _sweep_cache_due(parent: Path) -> None:
    """:func:`_sweep_cache`, unless a process began one less than :data:`SWEEP_INTERVAL_S` ago: a pool's
    workers and the commands run one after another do not each look at every folder of the cache (a
    cache of ~1000 folders cost each new process ~20 ms)."""
    stamp = parent / _SWEPT
    try:
        if time.time() - stamp.stat().st_mtime < SWEEP_INTERVAL_S:
            return
    except OSError:
        pass
    try:
        stamp.touch()
    except OSError:
        pass
    _sweep_cache(parent)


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
            elif name.startswith(".") and (".partial-" in name or ".damaged-" in name or name.startswith(".removed-")):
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


def archive_digest(fmu_path) -> str:
    """SHA-256 of an FMU archive, computed once per process and file version (the digest the cache
    files it under): a key for whatever depends only on the archive's bytes."""
    return EXTRACTED._digest(Path(fmu_path))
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
