"""Reliability, round 2 (issue 14): every numbered case of the issue as a test.

1. paths with non-ASCII characters, '%', '#' and spaces (FMU file names, $TMPDIR, work folders)
2. a damaged extraction cache is detected and repaired (build-fmus --force, cache clean)
3. SIGINT / SIGTERM stop a run at a step boundary, keep its rows, exit 130 / 143, leave nothing behind
4. output checked before the run, staged and renamed into place, locked, a full disk reported
5. upper limits on durations, steps, sweep sizes and way-points, with messages
6. one message and exit 2 instead of a traceback for unreadable swapped FMUs and scenarios
7. the smaller ones: way-point capacity, every fault in one round, a directory as FMU, no "-1 steps"

Runs that could crash the interpreter (case 1) or that receive signals (case 3) are command-line
runs in subprocesses; the others call ``main`` in-process.
"""
from __future__ import annotations

import errno
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

from auvcosim.orchestrator.cli import main
from auvcosim.orchestrator.cosim.master import reuse_extractions
from file_helpers import rezip, write

SHORT = "[run]\nduration = 5.0\n"
ODD = "odd ü%#x"          # every kind of character that broke instantiation, and a space


def _env(fmu_dir: Path, tmpdir: Path | None = None) -> dict:
    env = dict(os.environ, AUVCOSIM_FMU_DIR=str(fmu_dir), PYTHONDONTWRITEBYTECODE="1")
    if tmpdir is not None:
        tmpdir.mkdir(parents=True, exist_ok=True)
        env["TMPDIR"] = str(tmpdir)
    return env


def _cli(args, env, timeout=60.0, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "auvcosim.orchestrator.cli", *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=timeout, cwd=cwd)


def _csv_rows(path: Path) -> int:
    return len(path.read_text().splitlines()) - 1


# =============================================================================================
# 1. Paths
# =============================================================================================

def test_unusual_characters_in_the_fmu_name_and_in_tmpdir(fmu_dir, tmp_path):
    """A swapped FMU named with ü, %, # and a space, run with such a $TMPDIR, gives the same rows as
    the plain run (it used to end in SIGSEGV inside fmi2Instantiate, exit 139, no message)."""
    odd_fmu = tmp_path / f"ctrl {ODD}.fmu"
    shutil.copy(fmu_dir / "controller.fmu", odd_fmu)
    plain = write(tmp_path / "plain.toml", SHORT)
    swap = write(tmp_path / "swap.toml", SHORT + f'[components.controller]\nfmu = "{odd_fmu.name}"\n')
    ref = _cli(["run", plain, "--out", tmp_path / "ref"], _env(fmu_dir))
    assert ref.returncode == 0, ref.stderr
    odd_tmp = tmp_path / f"tmp {ODD}"
    for extra in ([], ["--step-timeout", "30"]):
        out = tmp_path / f"out {ODD}{len(extra)}"
        run = _cli(["run", swap, "--out", out, *extra], _env(fmu_dir, odd_tmp))
        assert run.returncode == 0, (run.returncode, run.stderr)
        assert (out / "results.csv").read_bytes() == (tmp_path / "ref" / "results.csv").read_bytes()
        assert "extracted under" in run.stderr        # the fallback from the unsafe $TMPDIR is said
    assert not any(p.name.startswith("auvcosim-watch-") for p in odd_tmp.iterdir())


_WORKDIR_RUN = """
import sys
from auvcosim.orchestrator.auv.auv_system import auv_system
from auvcosim.orchestrator.auv.mission import MissionConfig
from auvcosim.orchestrator.cosim.master import CoSimulation, Experiment
from auvcosim.orchestrator.cosim.errors import ConfigurationError
fmus = {n: f"%(fmu_dir)s/{n}.fmu" for n in ("plant", "sensors", "observer", "guidance", "controller")}
system = auv_system(MissionConfig(duration=2.0), fmus)
res = CoSimulation(system, workdir=sys.argv[1]).run(Experiment(stop_time=2.0))
print(res.status, len(res.time))
try:
    CoSimulation(system, workdir=sys.argv[1] + "/a%%20b").run(Experiment(stop_time=2.0))
except ConfigurationError as exc:
    print("refused:", exc)
"""


def test_an_explicit_work_folder_with_unusual_characters(fmu_dir, tmp_path):
    """Extraction into a folder the user names: pythonfmu FMUs get the resource URI in the form
    pythonfmu 0.7.0 decodes; a '%20' in the path (which it would turn into a space) is refused."""
    script = write(tmp_path / "run.py", _WORKDIR_RUN % {"fmu_dir": fmu_dir})
    proc = subprocess.run([sys.executable, str(script), str(tmp_path / f"work {ODD}")], env=_env(fmu_dir),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, (proc.returncode, proc.stderr)
    first, refused = proc.stdout.split("\n", 1)
    assert first == "ok 5"
    assert refused.startswith("refused:") and "cannot be loaded from a path containing '%20'" in refused


def test_resource_uri_forms(tmp_path):
    from auvcosim.orchestrator.cosim.fmu_paths import resource_uri, safe_name

    py = tmp_path / f"py {ODD}"
    (py / "resources").mkdir(parents=True)
    (py / "resources" / "slavemodule.txt").write_text("slave")
    other = tmp_path / f"c {ODD}"
    (other / "resources").mkdir(parents=True)
    assert resource_uri(py) == "file://" + str(py / "resources").replace(" ", "%20")
    assert resource_uri(other) == (other / "resources").as_uri()           # the standard form otherwise
    assert resource_uri(tmp_path) == (tmp_path / "resources").as_uri()     # nothing to work around
    assert safe_name("ctrl ü%#.x") == "ctrl____.x" and safe_name("..") == "fmu"


# =============================================================================================
# 2. The extraction cache cannot serve damaged content
# =============================================================================================

def _cache_folder(tmpdir: Path, stem: str) -> Path:
    (root,) = tmpdir.glob("auvcosim-fmu-cache-*")
    (folder,) = [p for p in root.iterdir() if p.name.startswith(stem + "-")]
    return folder


def _indices(out: Path) -> dict:
    return json.loads((out / "indices.json").read_text())["indices"]


@pytest.mark.parametrize("damage", ["edit params.py", "truncate the binary", "syntax error in the slave"])
def test_a_damaged_cache_entry_is_extracted_again(fmu_dir, tmp_path, damage):
    tmpdir = tmp_path / "tmp"
    env = _env(fmu_dir, tmpdir)
    scen = write(tmp_path / "s.toml", "[run]\nduration = 20.0\n")
    first = _cli(["run", scen, "--out", tmp_path / "a"], env)
    assert first.returncode == 0, first.stderr
    stem = "plant" if damage != "syntax error in the slave" else "controller"
    folder = _cache_folder(tmpdir, stem)
    if damage == "edit params.py":
        (target,) = folder.rglob("params.py")
        text = target.read_text()
        assert "5443.4" in text
        target.write_text(text.replace("5443.4", "25443.4"))      # the mass: J_uv 3.5e-4 -> 1.7e-3 before
    elif damage == "truncate the binary":
        (target,) = folder.glob("binaries/linux64/*.so")
        with open(target, "r+b") as fh:
            fh.truncate(4096)                                      # a bus error (exit 135) before
    else:
        target = folder / "resources" / ((folder / "resources" / "slavemodule.txt").read_text().strip() + ".py")
        target.write_text(target.read_text() + "\ndef broken(:\n")
    second = _cli(["run", scen, "--out", tmp_path / "b"], env)
    assert second.returncode == 0, (second.returncode, second.stderr)
    assert _indices(tmp_path / "b") == _indices(tmp_path / "a")
    assert (tmp_path / "b" / "results.csv").read_bytes() == (tmp_path / "a" / "results.csv").read_bytes()


def test_build_fmus_force_and_cache_clean_repair_the_cache(fmu_dir, tmp_path, monkeypatch, capsys):
    import tempfile

    from auvcosim.orchestrator.cosim import extraction as ec

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(fmu_dir))
    cache = type(ec.EXTRACTED)()
    folder = cache.folder(fmu_dir / "plant.fmu")
    (target,) = folder.rglob("params.py")
    target.write_text("damaged = True\n")
    os.utime(target, ns=(0, 0))
    # verify names the damaged entry
    assert main(["cache", "verify"]) == 1
    assert "plant" in capsys.readouterr().out
    # build-fmus --force drops the cache entries of the FMUs it (re)builds
    assert main(["build-fmus", "--force", "--out", str(tmp_path / "fmus")]) == 0
    assert not folder.exists()
    folder = type(ec.EXTRACTED)().folder(fmu_dir / "plant.fmu")
    assert "damaged" not in next(folder.rglob("params.py")).read_text()
    # cache clean removes every entry
    assert main(["cache", "clean"]) == 0
    assert "removed" in capsys.readouterr().out
    assert not folder.exists()
    assert main(["cache", "verify"]) == 0


# =============================================================================================
# 3. Interruptions
# =============================================================================================

# ~10 s of stepping (every signal arrives mid-run); two recorded signals: no plots, a quick write
LONG = '[run]\nduration = 40000.0\nrecord = ["plant.x", "plant.y"]\n'


#: ``auv-cosim`` with one change: its progress callback (a terminal's bar) marks the file argv[1] once the
#: run has made its first step -- how a test knows the stepping is under way whatever the machine's load
_MARKS_FIRST_STEP = (
    "import pathlib, sys\n"
    "from auvcosim.orchestrator import cli\n"
    "mark = pathlib.Path(sys.argv.pop(1))\n"
    "def _progress(label):\n"
    "    def progress(k, n):\n"
    "        if k >= 1 and not mark.exists():\n"
    "            mark.touch()\n"
    "    return progress, lambda: None\n"
    "cli._progress = _progress\n"
    "sys.exit(cli.main(sys.argv[1:]))\n")


def _signal_run(fmu_dir, tmp_path, sig, delay, extra=(), tag="") -> tuple:
    """Start a long run, wait until it has made its first step (a row is recorded), then ``delay`` s
    more, and send ``sig``."""
    tmpdir = tmp_path / f"tmp{tag}"
    out = tmp_path / f"out{tag}"
    mark = tmp_path / f"stepped{tag}"
    scen = tmp_path / "long.toml"
    if not scen.exists():
        write(scen, LONG)
    proc = subprocess.Popen([sys.executable, "-c", _MARKS_FIRST_STEP, str(mark), "run", str(scen), "--out", str(out),
                             *extra], env=_env(fmu_dir, tmpdir), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while not mark.exists() and proc.poll() is None and time.monotonic() - t0 < 120:
        time.sleep(0.02)
    assert mark.exists(), "the run made no step"
    time.sleep(delay)
    sent = time.monotonic()
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=60)
    return proc.returncode, stdout, stderr, time.monotonic() - sent, out, tmpdir


def _assert_clean_stop(rc, stdout, stderr, waited, out, tmpdir, sig):
    assert rc == 128 + sig, (rc, stderr)
    assert "Traceback" not in stderr and "KeyboardInterrupt" not in stderr, stderr
    assert waited < 5.0
    leftovers = [p.name for p in tmpdir.iterdir() if p.name.startswith("auvcosim-watch-")]
    assert not leftovers, leftovers
    if (out / "indices.json").exists():                   # stopped while stepping: the rows so far, marked
        meta = json.loads((out / "indices.json").read_text())
        assert meta["status"] == "interrupted" and meta["stopped_by"] == signal.Signals(sig).name
        rows = _csv_rows(out / "results.csv")
        assert rows == meta["samples"] + 1 or rows == meta["samples"] == 0   # (0: stopped while loading)
        assert "interrupted by" in stderr
        return rows > 1
    assert "interrupted" in stderr                        # before the run started: nothing to keep
    return False


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_stop_the_run_cleanly_many_times(fmu_dir, tmp_path, sig):
    """The race that failed: a signal at a random moment of the stepping. Every try must stop at a step
    boundary, keep the rows, mark why, exit 128 + signal, and never print a traceback."""
    rng = random.Random(sig)
    for tries in range(5):
        res = _signal_run(fmu_dir, tmp_path, sig, rng.uniform(0.2, 0.6), tag=str(tries))
        assert _assert_clean_stop(*res, sig)          # stopped in the stepping, rows kept


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_stop_a_watched_run_and_its_child(fmu_dir, tmp_path, sig):
    """With --step-timeout: no 10 s wait, the rows kept, the child and its folder gone."""
    for tries in range(2):
        res = _signal_run(fmu_dir, tmp_path, sig, 0.8 + 0.4 * tries, ["--step-timeout", "20"], tag=f"w{tries}")
        assert _assert_clean_stop(*res, sig)
        tmpdir = res[-1]
        # no process of this run is left (the child would carry the private TMPDIR in its environment)
        for env in Path("/proc").glob("[0-9]*/environ"):
            try:
                assert f"TMPDIR={tmpdir}".encode() not in env.read_bytes()
            except (OSError, PermissionError):
                continue


def test_a_stop_request_ends_the_step_loop_at_a_boundary(built_fmus):
    """In-process: the flag set by the handler stops the loop; every instance is freed; rows kept."""
    from auvcosim.orchestrator.cosim import interrupt
    from auvcosim.orchestrator.auv.auv_system import auv_system
    from auvcosim.orchestrator.auv.mission import MissionConfig
    from auvcosim.orchestrator.cosim.master import CoSimulation, Experiment

    system = auv_system(MissionConfig(duration=50.0), built_fmus)
    calls = []

    def progress(k, n):
        calls.append(k)
        if k == 17:
            interrupt.request_stop("SIGTERM")

    with interrupt.stop_on_signals():
        res = CoSimulation(system).run(Experiment(stop_time=50.0), progress=progress)
    assert res.status == "interrupted" and res.stopped_by == "SIGTERM"
    assert len(res.time) == 18 and calls[-1] == 17
    assert "SIGTERM" in str(res.error) and "t = 8.5 s" in str(res.error)
    assert interrupt.stop_requested() is None                       # the scope reset it
    again = CoSimulation(system).run(Experiment(stop_time=5.0))
    assert again.status == "ok" and len(again.time) == 11


# =============================================================================================
# 4. Output
# =============================================================================================

def test_out_is_checked_before_the_run(fmu_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(fmu_dir))
    scen = write(tmp_path / "s.toml", SHORT)
    afile = write(tmp_path / "afile", "keep")
    t0 = time.perf_counter()
    assert main(["run", str(scen), "--out", str(afile)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is an existing file" in err and time.perf_counter() - t0 < 1.0
    assert afile.read_text() == "keep"
    assert main(["sweep", str(write(tmp_path / "sw.toml", "seeds = [1]\n" + SHORT)), "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["export-ssp", str(scen), str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    assert main(["reproduce", "--out", str(afile)]) == 2
    assert "is an existing file" in capsys.readouterr().err


def _mount_tmpfs(path: Path, size: str, ro: bool = False) -> bool:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    path.mkdir(parents=True, exist_ok=True)
    opts = f"size={size}" + (",ro" if ro else "")
    return subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(path)], capture_output=True).returncode == 0


def _umount(path: Path) -> None:
    subprocess.run(["umount", str(path)], capture_output=True)


def test_a_read_only_out_is_refused_before_the_run(fmu_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(fmu_dir))
    scen = write(tmp_path / "s.toml", SHORT)
    ro = tmp_path / "ro"
    mounted = _mount_tmpfs(ro, "1m", ro=True)
    if not mounted:
        if os.geteuid() == 0:
            pytest.skip("needs a read-only mount (root without mount) or a non-root user")
        ro.mkdir()
        ro.chmod(0o555)
    try:
        assert main(["run", str(scen), "--out", str(ro / "res")]) == 2
        err = capsys.readouterr().err
        assert "is not writable" in err and err.count("\n") == 1
    finally:
        if mounted:
            _umount(ro)


def test_a_full_disk_keeps_the_previous_result(fmu_dir, tmp_path, capsys, monkeypatch):
    """A small tmpfs (root) holding a good result: a longer run into it is refused for lack of space
    before it runs; a write that still fails (simulated ENOSPC in the middle of results.csv) leaves the
    previous files byte for byte."""
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(fmu_dir))
    small = tmp_path / "small"
    mounted = _mount_tmpfs(small, "400k")
    out = small / "res"
    try:
        assert main(["run", str(write(tmp_path / "s.toml", SHORT)), "--out", str(out)]) == 0
        before = {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")}
        capsys.readouterr()
        if mounted:
            assert main(["run", str(write(tmp_path / "l.toml", "[run]\nduration = 2000.0\n")), "--out", str(out)]) == 2
            err = capsys.readouterr().err
            assert "MB free" in err and err.count("\n") == 1
        from auvcosim.orchestrator.cosim.master import CosimResult

        real = CosimResult.write_csv

        def full(self, path):
            real(self, path)
            with open(path, "r+b") as fh:           # a write that the disk refuses half-way
                fh.truncate(os.path.getsize(path) // 2)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))

        monkeypatch.setattr(CosimResult, "write_csv", full)
        assert main(["run", str(write(tmp_path / "m.toml", "[run]\nduration = 10.0\n")), "--out", str(out)]) == 1
        err = capsys.readouterr().err
        assert "No space left on device" in err and "unchanged" in err and "Traceback" not in err
        after = {p.name: p.read_bytes() for p in out.iterdir() if not p.name.startswith(".")}
        assert after == before
        assert not [p for p in out.iterdir() if p.name.startswith(".auv-cosim-staging")]
    finally:
        if mounted:
            _umount(small)


def test_concurrent_runs_into_one_folder_do_not_interleave(fmu_dir, tmp_path):
    """Two runs of different seeds started together into one --out (each ~1.5 s of stepping, so they
    overlap): the second is refused while the first holds the folder; results.csv is one run's file,
    whole (before: both exit 0, and 1 try in 5 left rows of one and the tail of the other)."""
    env = _env(fmu_dir)
    out = tmp_path / "shared"
    scen = {s: write(tmp_path / f"seed{s}.toml", f'[run]\nduration = 3000.0\nrecord = ["plant.x", "plant.y"]\n'
                                                          f"[noise]\nenabled = true\nseed = {s}\n")
            for s in (1, 2)}
    refs = {}
    for s, path in scen.items():
        assert _cli(["run", path, "--out", tmp_path / f"ref{s}"], env).returncode == 0
        refs[s] = (tmp_path / f"ref{s}" / "results.csv").read_bytes()
    assert refs[1] != refs[2]
    procs = [subprocess.Popen([sys.executable, "-m", "auvcosim.orchestrator.cli", "run", str(scen[s]), "--out",
                               str(out)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for s in (1, 2)]
    results = [(p.wait(timeout=120), p.stderr.read()) for p in procs]
    for p in procs:
        p.stdout.close()
        p.stderr.close()
    codes = sorted(rc for rc, _ in results)
    assert codes == [0, 2], results
    assert any("in use by another auv-cosim run" in err for rc, err in results if rc == 2)
    assert (out / "results.csv").read_bytes() in refs.values()


def test_a_held_folder_is_refused_at_once(fmu_dir, tmp_path, capsys, monkeypatch):
    from auvcosim.orchestrator.cosim.output import OutputDir

    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(fmu_dir))
    with OutputDir(tmp_path / "busy"):
        assert main(["run", str(write(tmp_path / "s.toml", SHORT)), "--out", str(tmp_path / "busy")]) == 2
    err = capsys.readouterr().err
    assert f"in use by another auv-cosim run (pid {os.getpid()})" in err
    assert not (tmp_path / "busy" / "results.csv").exists()


# =============================================================================================
# 5. Limits
# =============================================================================================

LIMITS = {
    "duration 1e12": ("[run]\nduration = 1e12\n", ["duration = 1000000000000.0 s", "allowed range (0.0, 1000000.0]"]),
    "step = duration = 1e300": ("[run]\nduration = 1e300\nstep = 1e300\n", ["duration = 1e+300", "step = 1e+300"]),
    "too many steps": ("[run]\nduration = 900000.0\nstep = 0.1\n", ["9e+06 steps", "limit of 2000000 steps"]),
}


@pytest.mark.parametrize("case", sorted(LIMITS))
def test_durations_and_steps_beyond_the_limits_are_refused(tmp_path, capsys, case):
    text, needles = LIMITS[case]
    t0 = time.perf_counter()
    assert main(["run", str(write(tmp_path / "s.toml", text))]) == 2
    err = capsys.readouterr().err
    assert time.perf_counter() - t0 < 2.0 and "Traceback" not in err
    for n in needles:
        assert n in err, (n, err)


def test_the_recorder_refuses_more_rows_than_memory_holds(built_fmus):
    from auvcosim.orchestrator.auv.auv_system import auv_system
    from auvcosim.orchestrator.auv.mission import MissionConfig
    from auvcosim.orchestrator.cosim.errors import ConfigurationError
    from auvcosim.orchestrator.cosim.master import CoSimulation, Experiment

    system = auv_system(MissionConfig(duration=5.0), built_fmus)
    with pytest.raises(ConfigurationError, match=r"memory") as info:
        CoSimulation(system).run(Experiment(stop_time=1e12, step_size=0.5))
    assert "TiB" not in str(info.value) and "rows" in str(info.value)


def test_a_sweep_beyond_the_run_limit_is_refused_at_once(tmp_path, capsys):
    t0 = time.perf_counter()
    assert main(["sweep", str(write(tmp_path / "sw.toml", "n_seeds = 100000000\n" + SHORT))]) == 2
    assert "n_seeds = 100000000 must be an integer in [1, 100000]" in capsys.readouterr().err
    spec = ("seeds = [0, 1, 2, 3]\n" + SHORT + "[grid]\n"
            f'"guidance.u_c" = {[1.0 + i / 100 for i in range(200)]}\n"guidance.rho0" = {[5.0 + i for i in range(200)]}\n')
    assert main(["sweep", str(write(tmp_path / "grid.toml", spec))]) == 2
    assert "160000 runs (200 x 200 x 4 seeds), more than the limit of 100000" in capsys.readouterr().err
    assert time.perf_counter() - t0 < 3.0


def test_reproduce_and_sweep_options_out_of_range_give_one_message(tmp_path, capsys):
    for argv, needle in ((["reproduce", "--seeds", "100000000"], "--seeds: 100000000 must be an integer in [2, 10000]"),
                         (["reproduce", "--seeds", "-1"], "--seeds: -1 must be"),
                         (["reproduce", "--workers", "0"], "--workers: 0 must be an integer in [1, 256]")):
        t0 = time.perf_counter()
        assert main(argv + ["--out", str(tmp_path / "r")]) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1 and time.perf_counter() - t0 < 2.0
    assert not (tmp_path / "r").exists()


# =============================================================================================
# 6. One message and exit 2 for unreadable swapped FMUs and scenario files
# =============================================================================================

def _bad_fmus(fmu_dir: Path, tmp: Path) -> dict:
    src = fmu_dir / "controller.fmu"
    md = "modelDescription.xml"
    linux = "binaries/linux64/"
    return {
        "no modelDescription.xml": (rezip(src, tmp / "nomd.fmu", drop=(md,)), "has no modelDescription.xml"),
        "malformed XML": (rezip(src, tmp / "badxml.fmu", edit=lambda n, d: d[:200] if n == md else d),
                          "modelDescription.xml cannot be read"),
        "FMI 1.0": (rezip(src, tmp / "fmi1.fmu", edit=lambda n, d: d.replace(b'fmiVersion="2.0"', b'fmiVersion="1.0"')
                           if n == md else d), "is an FMI 1.0 FMU"),
        "no linux64 binary": (rezip(src, tmp / "win.fmu", drop=[n for n in zipfile.ZipFile(src).namelist()
                                                                 if n.startswith("binaries/win64")],
                                     rename=lambda n: n.replace(linux, "binaries/win64/").replace(".so", ".dll")),
                              "has no binary for this platform (linux64"),
    }


def test_unreadable_swapped_fmus_and_scenarios_give_one_message(fmu_dir, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(fmu_dir))
    cases = {name: (SHORT + f'[components.controller]\nfmu = "{path.name}"\n', needle)
             for name, (path, needle) in _bad_fmus(fmu_dir, tmp_path).items()}
    cases["string parameter"] = (SHORT + f'[components.controller]\nfmu = "{fmu_dir / "controller.fmu"}"\n'
                                 'parameters = { law = "dcal" }\n', "law = 'dcal' is not a valid Integer value")
    cases["scenario not UTF-8"] = (b'name = "\xff\xfe"\n', "is not UTF-8 text")
    with reuse_extractions(False):   # these archives stay out of the process's record of cache folders
        for name, (text, needle) in cases.items():
            path = tmp_path / f"{name.replace(' ', '_')}.toml"
            path.write_bytes(text if isinstance(text, bytes) else text.encode())
            for command in (["run", str(path)], ["export-ssp", str(path), str(tmp_path / "x.ssp")]):
                if name == "no linux64 binary" and command[0] == "export-ssp":
                    assert main(command) == 0          # an SSP may carry FMUs for another platform
                    (tmp_path / "x.ssp").unlink()
                    capsys.readouterr()
                    continue
                assert main(command) == 2, (name, command)
                captured = capsys.readouterr()
                err = captured.err
                assert needle in err, (name, command, err)
                assert err.startswith("auv-cosim: error:") and "Traceback" not in err and "internal error" not in err
            assert not (tmp_path / "x.ssp").exists()
    # the sweep reports a non-UTF-8 spec the same way
    sw = tmp_path / "sw.toml"
    sw.write_bytes(b'seeds = [1]\nname = "\xff"\n')
    assert main(["sweep", str(sw)]) == 2
    assert "is not UTF-8 text" in capsys.readouterr().err


# =============================================================================================
# 7. Smaller ones
# =============================================================================================

def _waypoints(n: int) -> str:
    return "[guidance]\nwaypoints = [" + ", ".join(f"[{10.0 * i}, {float(i % 2)}]" for i in range(n)) + "]\n"


@pytest.mark.parametrize("n", [33, 10_000])
def test_way_points_beyond_the_fmus_capacity_are_named_with_it(fmu_dir, tmp_path, capsys, monkeypatch, n):
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(fmu_dir))
    assert main(["run", str(write(tmp_path / "wp.toml", SHORT + _waypoints(n)))]) == 2
    err = capsys.readouterr().err
    assert f"waypoints has {n} way-points" in err and "holds at most 32" in err
    assert err.count("\n") == 1                        # not a 19 936-line list


def test_every_fault_of_a_scenario_in_one_round(tmp_path, capsys):
    text = ("vehicle = 3\n[run]\nduration = -1\n[guidance]\nrho0 = -1\n"
            "waypoints = [[0, 0]]\n[controller]\nlaw = 'foo'\n")
    assert main(["run", str(write(tmp_path / "s.toml", text))]) == 2
    err = capsys.readouterr().err
    for needle in ("[vehicle] must be a table", "duration = -1.0 s", "rho0 = -1.0 m", "waypoints has 1 row",
                   "law = 'foo'"):
        assert err.count(needle) == 1, (needle, err)
    assert "5 problems" in err and "unknown top-level key" not in err


def test_a_directory_given_as_fmu(tmp_path, capsys):
    (tmp_path / "dir.fmu").mkdir()
    assert main(["run", str(write(tmp_path / "s.toml", SHORT + '[components.controller]\nfmu = "dir.fmu"\n'))]) == 2
    assert "is a directory, not an .fmu file" in capsys.readouterr().err


def _broken_controller(fmu_dir: Path, dst: Path, tail: bytes) -> Path:
    def edit(name, data):
        top = name.startswith("resources/fmu_controller") and name.endswith(".py") and name.count("/") == 1
        return data + tail if top else data

    return rezip(fmu_dir / "controller.fmu", dst, edit=edit)


def test_a_slave_module_that_does_not_compile_is_refused_before_instantiation(fmu_dir, tmp_path, capsys, monkeypatch):
    """pythonfmu 0.7.0 does not survive a failed import of its slave module once a module of that name
    was loaded in the process (SIGSEGV in fmi2Instantiate): a source that does not compile is a
    configuration error found before the call."""
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(fmu_dir))
    bad = _broken_controller(fmu_dir, tmp_path / "syntax.fmu", b"\ndef broken(:\n")
    assert main(["run", str(write(tmp_path / "ok.toml", SHORT))]) == 0          # the good one is loaded now
    assert main(["run", str(write(tmp_path / "s.toml", SHORT + f'[components.controller]\nfmu = "{bad}"\n'))]) == 2
    err = capsys.readouterr().err
    assert "does not compile (line" in err and "invalid syntax" in err


def test_a_run_that_fails_before_its_first_step_reports_what_it_wrote(fmu_dir, tmp_path):
    """A controller whose slave module raises when imported: fmi2Instantiate fails, no row is recorded;
    the summary says so (it printed "-1 steps") and lists only the files written (it listed plots)."""
    bad = _broken_controller(fmu_dir, tmp_path / "boom.fmu", b"\nraise RuntimeError('boom at import')\n")
    out = tmp_path / "out"
    run = _cli(["run", write(tmp_path / "s.toml", SHORT + f'[components.controller]\nfmu = "{bad}"\n'), "--out", out],
               _env(fmu_dir))
    assert run.returncode == 1, run.stderr
    assert "-1 steps" not in run.stdout and "no step" in run.stdout
    assert "plots" not in run.stdout and "png" not in run.stdout
    assert "fmi2Instantiate" in run.stderr and "boom at import" in run.stderr
    listed = run.stdout.split("(")[-1].split(")")[0].split(", ")
    assert sorted(listed) == sorted(p.name for p in out.iterdir() if not p.name.startswith("."))


def test_a_sweep_over_the_seed_with_the_noise_off_is_refused(tmp_path, capsys):
    for text, needle in (("seeds = [1, 2]\n" + SHORT + "[noise]\nenabled = false\n", "enabled = false"),
                         (SHORT + '[grid]\n"noise.seed" = [1, 2]\n', "the noise is off")):
        assert main(["sweep", str(write(tmp_path / "sw.toml", text))]) == 2
        err = capsys.readouterr().err
        assert needle in err and "same result" in err
