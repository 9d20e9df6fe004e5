"""The record of a complete FMU extraction, and its verification.

When an extraction is complete, it receives a manifest file (JSON): the SHA-256 of the
archive it came from and, for every file extracted or compiled into the folder, its size, SHA-256,
modification time and inode change time. A folder is served only if it matches:

* the **quick check** (:func:`quick_check`) compares each listed file's size, mtime and ctime with the
  manifest (one ``stat`` per file: ~0.3 ms for an FMU of 60 files). An edit, a truncation, a deleted
  file, even a content change whose mtime was set back (the ctime then moves; no user can set it)
  fails it;
* on any difference the **full check** (:func:`full_check`) hashes every listed file. A folder whose
  contents still match (it was only copied or touched) gets its times recorded again; one that does
  not is damaged and extracted afresh.

Files added to the folder later (the bytecode another Python version writes beside ours) are not
listed and not checked: nothing that was extracted can change unseen.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

FORMAT = 1


def _files(folder: Path, skip):
    for root, dirs, files in os.walk(folder):
        dirs.sort()
        for name in sorted(files):
            path = os.path.join(root, name)
            rel = os.path.relpath(path, folder)
            if rel not in skip:
                yield rel, path


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def make_manifest(folder: Path, digest: str, skip=()) -> dict:
    """The manifest of ``folder`` as it is now (every file but those named in ``skip``)."""
    files = {}
    for rel, path in _files(folder, set(skip)):
        st = os.lstat(path)
        files[rel] = [st.st_size, _sha256(path), st.st_mtime_ns, st.st_ctime_ns]
    return {"format": FORMAT, "digest": digest, "files": files}


def read_manifest(marker: Path, digest: str) -> dict | None:
    """The manifest in ``marker`` if it is one for archive ``digest`` (else None: incomplete, of the
    earlier plain-digest form, or for other content)."""
    try:
        data = json.loads(marker.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("digest") != digest:
        return None
    if not isinstance(data.get("files"), dict):
        return None
    return data


def write_manifest(marker: Path, manifest: dict) -> None:
    """Write ``manifest`` into ``marker`` atomically (a temporary file renamed onto it)."""
    tmp = marker.with_name(f"{marker.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(manifest, sort_keys=True))
    os.replace(tmp, marker)


def quick_check(folder: Path, manifest: dict) -> bool:
    """Every listed file exists with its recorded size, mtime and ctime."""
    for rel, (size, _, mtime, ctime) in manifest["files"].items():
        try:
            st = os.lstat(folder / rel)
        except OSError:
            return False
        if st.st_size != size or st.st_mtime_ns != mtime or st.st_ctime_ns != ctime:
            return False
    return True


def full_check(folder: Path, manifest: dict) -> list[str]:
    """The listed files that are missing or whose content differs (empty: the folder is intact)."""
    bad = []
    for rel, (size, sha, _, _) in manifest["files"].items():
        path = folder / rel
        try:
            ok = os.lstat(path).st_size == size and _sha256(str(path)) == sha
        except OSError:
            ok = False
        if not ok:
            bad.append(rel)
    return bad


def restamp(folder: Path, manifest: dict) -> dict:
    """``manifest`` with the files' current mtimes and ctimes (after a full check passed)."""
    files = {}
    for rel, (size, sha, _, _) in manifest["files"].items():
        st = os.lstat(folder / rel)
        files[rel] = [size, sha, st.st_mtime_ns, st.st_ctime_ns]
    return dict(manifest, files=files)
