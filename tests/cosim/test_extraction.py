"""The extraction cache shared by content (extraction._ExtractedFMUs): atomic, repaired, swept."""
import multiprocessing
import os
import tempfile
import time
from pathlib import Path

import pytest

from auvcosim.orchestrator.cosim import extraction


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache object whose root lies under tmp_path."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    return extraction._ExtractedFMUs()


def _extract_in_child(fmu, tmpdir, conn):
    tempfile.tempdir = tmpdir
    conn.send(str(extraction._ExtractedFMUs().folder(fmu)))
    conn.close()


def test_one_folder_per_content_complete_and_reused(cache, built_fmus):
    a = cache.folder(built_fmus["plant"])
    assert (a / "modelDescription.xml").is_file() and (a / extraction._COMPLETE).is_file()
    assert cache.folder(built_fmus["plant"]) == a
    other = extraction._ExtractedFMUs()                     # another process's view of the same cache
    assert other.folder(built_fmus["plant"]) == a
    assert cache.folder(built_fmus["sensors"]) != a
    assert not [p for p in cache.root().iterdir() if ".partial-" in p.name]
    # compiled once at extraction, whatever PYTHONDONTWRITEBYTECODE says: every source has its bytecode
    sources = list((a / "resources").rglob("*.py"))
    cached = {p.name.split(".")[0] for p in (a / "resources").rglob("__pycache__/*.pyc")}
    assert sources and {p.stem for p in sources} <= cached


def test_concurrent_processes_share_one_extraction(tmp_path, built_fmus, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    ctx = multiprocessing.get_context("spawn")
    pipes, procs = [], []
    for _ in range(3):
        recv, send = ctx.Pipe(duplex=False)
        p = ctx.Process(target=_extract_in_child, args=(str(built_fmus["observer"]), str(tmp_path), send))
        p.start()
        send.close()
        pipes.append(recv)
        procs.append(p)
    folders = {r.recv() for r in pipes}
    for p in procs:
        p.join(30)
    assert len(folders) == 1
    folder = Path(folders.pop())
    assert (folder / "modelDescription.xml").is_file()
    left = [p.name for p in folder.parent.iterdir() if p.name != extraction._SWEPT]   # (the sweep's stamp)
    assert left == [folder.name]     # no partial copies left


def test_a_damaged_folder_is_extracted_again(cache, built_fmus):
    a = cache.folder(built_fmus["plant"])
    (a / extraction._COMPLETE).unlink()
    (a / "modelDescription.xml").unlink()
    fresh = extraction._ExtractedFMUs()
    b = fresh.folder(built_fmus["plant"])
    assert b == a and (b / "modelDescription.xml").is_file() and (b / extraction._COMPLETE).is_file()


def test_the_sweep_removes_unused_extractions_partials_and_dead_process_folders(cache, built_fmus):
    old = cache.folder(built_fmus["plant"])
    recent = cache.folder(built_fmus["sensors"])
    stale = time.time() - extraction.CACHE_MAX_AGE_S - 60
    os.utime(old / extraction._COMPLETE, (stale, stale))
    root = cache.root()
    partial = root / ".x.partial-abc"
    partial.mkdir()
    os.utime(partial, (time.time() - 7200, time.time() - 7200))
    dead = root / "999999999-olddir"                   # the earlier per-process layout, process gone
    dead.mkdir()
    alive = root / f"{os.getpid()}-mine"
    alive.mkdir()
    extraction._sweep_cache(root)
    assert not old.exists() and not partial.exists() and not dead.exists()
    assert recent.exists() and alive.exists()


def test_the_cache_is_swept_by_one_process_per_interval(cache, built_fmus):
    root = cache.root()
    cache.folder(built_fmus["plant"])                  # this process swept: the stamp is fresh
    assert (root / extraction._SWEPT).is_file()
    partial = root / ".y.partial-abc"
    partial.mkdir()
    os.utime(partial, (time.time() - 7200, time.time() - 7200))
    extraction._ExtractedFMUs().folder(built_fmus["plant"])   # another process within the interval
    assert partial.exists()
    old = time.time() - extraction.SWEEP_INTERVAL_S - 1
    os.utime(root / extraction._SWEPT, (old, old))
    extraction._ExtractedFMUs().folder(built_fmus["plant"])   # the interval is over: it sweeps
    assert not partial.exists() and (root / extraction._SWEPT).stat().st_mtime > old + 1


def test_an_extraction_named_like_a_process_folder_is_kept(cache, built_fmus, tmp_path):
    import shutil

    a = cache.folder(built_fmus["plant"])
    digits = a.with_name("2024-" + a.name.split("-", 1)[1])   # an FMU file called 2024.fmu
    shutil.copytree(a, digits)
    extraction._sweep_cache(cache.root())
    assert digits.exists() and a.exists()


def test_a_cache_root_owned_by_someone_else_is_not_used(tmp_path, monkeypatch, built_fmus):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    uid = os.getuid()
    shared = tmp_path / f"auvcosim-fmu-cache-{uid}"
    shared.mkdir(mode=0o777)
    os.chmod(shared, 0o777)                              # group/world writable: not ours to trust
    cache = extraction._ExtractedFMUs()
    folder = cache.folder(built_fmus["plant"])
    assert shared not in folder.parents and (folder / "modelDescription.xml").is_file()
    assert folder.parent.name.startswith("auvcosim-fmu-cache-private-")
