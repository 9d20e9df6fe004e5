"""Files the tests write: text files, archives edited for the tests of malformed FMUs and SSPs (imported from
tests/auv and tests/cosim; pytest puts tests/ on ``sys.path`` for its conftest.py; the name is unique under tests/)."""
import zipfile
from pathlib import Path


def write(path: Path, text: str) -> Path:
    """``text`` written to ``path``; returns ``path``."""
    path.write_text(text)
    return path


def rezip(src: Path, dst: Path, edit=None, drop=(), add=None, rename=None) -> Path:
    """A copy of archive ``src`` at ``dst`` with entries dropped, edited (``edit(name, bytes) -> bytes``),
    renamed (``rename(name) -> name``) or added (``add``: {name: bytes})."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for info in zin.infolist():
            if info.filename in drop:
                continue
            data = zin.read(info)
            if edit is not None:
                data = edit(info.filename, data)
            zout.writestr(info if rename is None else rename(info.filename), data)
        for name, data in (add or {}).items():
            zout.writestr(name, data)
    return dst
