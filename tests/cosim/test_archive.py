"""Safe extraction refuses crafted archives and writes nothing outside its folder."""
import stat
import zipfile

import pytest

from auvcosim.orchestrator.cosim.archive import check_archive, safe_extract
from auvcosim.orchestrator.cosim.errors import ArchiveError


def _zip(path, entries):
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name, data, mode in entries:
            info = zipfile.ZipInfo(name)
            info.external_attr = mode << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, data)
    return path


def test_good_archive_extracts(tmp_path):
    arc = _zip(tmp_path / "ok.fmu", [("modelDescription.xml", b"<x/>", 0o644), ("resources/a.txt", b"a", 0o644)])
    out = safe_extract(arc, tmp_path / "out")
    assert (out / "resources" / "a.txt").read_bytes() == b"a"


@pytest.mark.parametrize("name,mode,why", [
    ("/etc/evil", 0o644, "absolute"),
    ("../evil", 0o644, "'..'"),
    ("resources/../../evil", 0o644, "'..'"),
    ("C:/evil", 0o644, "absolute"),
    ("link", stat.S_IFLNK | 0o777, "symbolic link"),
])
def test_crafted_entries_are_refused_and_nothing_written(tmp_path, name, mode, why):
    arc = _zip(tmp_path / "bad.fmu", [("modelDescription.xml", b"<x/>", 0o644), (name, b"/etc/passwd", mode)])
    dest = tmp_path / "sub" / "out"
    with pytest.raises(ArchiveError, match=why):
        safe_extract(arc, dest)
    assert not dest.exists()
    assert not (tmp_path / "evil").exists() and not (tmp_path / "sub" / "evil").exists()


def test_zip_bomb_and_entry_count_limits(tmp_path):
    bomb = _zip(tmp_path / "bomb.fmu", [("big.bin", b"\0" * (8 << 20), 0o644)])
    with pytest.raises(ArchiveError, match="expands"):
        check_archive(bomb)
    with pytest.raises(ArchiveError, match="exceeds the limit"):
        check_archive(bomb, max_total_bytes=1 << 20, max_ratio=1e9)
    many = _zip(tmp_path / "many.fmu", [(f"f{i}", b"x", 0o644) for i in range(30)])
    with pytest.raises(ArchiveError, match="30 entries"):
        check_archive(many, max_entries=10)


def test_missing_or_corrupt_archive(tmp_path):
    with pytest.raises(ArchiveError, match="does not exist"):
        check_archive(tmp_path / "nope.fmu")
    junk = tmp_path / "junk.fmu"
    junk.write_bytes(b"not a zip")
    with pytest.raises(ArchiveError, match="not a valid zip"):
        check_archive(junk)
