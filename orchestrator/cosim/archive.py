"""Safe extraction of FMU and SSP archives (zip files).

An FMU runs native and Python code: run only FMUs you trust. Extraction itself must still never
write outside its folder, follow links, or exhaust the disk: entries with absolute paths, ``..``
components, drive letters, or symbolic links are refused, and archives beyond a total size or an
entry count are refused before anything is written (zip bombs).
"""
from __future__ import annotations

import os
import stat
import zipfile
from pathlib import Path, PurePosixPath

from .errors import ArchiveError

MAX_TOTAL_BYTES = 2 * 1024 ** 3     # uncompressed size limit of one archive
MAX_ENTRIES = 20_000                # entry-count limit of one archive
MAX_RATIO = 1000.0                  # uncompressed/compressed limit of one entry


def check_archive(path, *, max_total_bytes: int = MAX_TOTAL_BYTES, max_entries: int = MAX_ENTRIES,
                  max_ratio: float = MAX_RATIO) -> list[zipfile.ZipInfo]:
    """Return the archive's entries after checking every one; raise ArchiveError listing all problems."""
    path = Path(path)
    if not path.is_file():
        raise ArchiveError(f"archive {str(path)!r} does not exist or is not a file")
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile as exc:
        raise ArchiveError(f"archive {str(path)!r} is not a valid zip file: {exc}") from None
    with zf:
        infos = zf.infolist()
    problems: list[str] = []
    if len(infos) > max_entries:
        problems.append(f"{len(infos)} entries exceed the limit of {max_entries}")
    total = 0
    for info in infos:
        name = info.filename
        pure = PurePosixPath(name.replace("\\", "/"))
        if name.startswith(("/", "\\")) or (len(name) > 1 and name[1] == ":"):
            problems.append(f"entry {name!r} has an absolute path")
        elif ".." in pure.parts:
            problems.append(f"entry {name!r} contains '..'")
        mode = info.external_attr >> 16
        if stat.S_ISLNK(mode):
            problems.append(f"entry {name!r} is a symbolic link")
        total += info.file_size
        if info.compress_size > 0 and info.file_size / info.compress_size > max_ratio and info.file_size > 1 << 20:
            problems.append(f"entry {name!r} expands {info.file_size / info.compress_size:.0f}x "
                            f"(limit {max_ratio:g}x)")
    if total > max_total_bytes:
        problems.append(f"uncompressed size {total} bytes exceeds the limit of {max_total_bytes} bytes")
    if problems:
        raise ArchiveError(f"refusing to extract {str(path)!r}: " + "; ".join(problems))
    return infos


def safe_extract(path, dest, **limits) -> Path:
    """Extract archive ``path`` into folder ``dest`` (created) after :func:`check_archive`.

    Every target is resolved and checked to lie inside ``dest``; files are written with the
    archive's sizes enforced while streaming. Returns ``dest`` as a Path.
    """
    infos = check_archive(path, **limits)
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    root = dest.resolve()
    with zipfile.ZipFile(path) as zf:
        for info in infos:
            target = (root / info.filename).resolve()
            if target != root and root not in target.parents:
                raise ArchiveError(f"refusing to extract {str(path)!r}: entry {info.filename!r} escapes the folder")
            if info.is_dir():
                target.mkdir(parents=True, exist_ok=True)
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            written = 0
            with zf.open(info) as src, open(target, "wb") as dst:
                while chunk := src.read(1 << 20):
                    written += len(chunk)
                    if written > info.file_size:
                        raise ArchiveError(f"refusing to extract {str(path)!r}: entry {info.filename!r} "
                                           "is larger than its header says")
                    dst.write(chunk)
            mode = (info.external_attr >> 16) & 0o777
            if mode:
                os.chmod(target, mode & 0o755)
    return dest
