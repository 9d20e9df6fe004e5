"""Reliability, round 3 (issue 25): one output and interruption policy for every command; each numbered
defect of the issue as a test (``test_dNN_...``, NN its number).

Cells that can be checked in-process go through ``main(argv)``; what needs a real signal, a real pipe
or a killed parent runs the command line in a subprocess with a private ``$TMPDIR`` (so that nothing
of it can hide in the shared temporary folder). The command-by-command matrix is in
``tests/test_command_matrix.py``.
"""
from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from auvcosim.orchestrator.cli import main
from auvcosim.orchestrator.cosim.output import OutputDir
from signal_helpers import (ClosedPipe, assert_clean_interrupt, cli_env, kill_and_wait_for_none_alive, leftovers,
                            live_processes, loaded, signal_command)

HERE = Path(__file__).resolve().parent
PLAIN = HERE / "plain_controller"
SHORT = "[run]\nduration = 5.0\n"
#: 20 s of noisy DCAL, the probe's scenario
NOISY = "[run]\nduration = 20.0\n[controller]\nlaw = \"dcal\"\n[noise]\nenabled = true\n"


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def fmu_dir(built_fmus):
    return Path(built_fmus["plant"]).parent


@pytest.fixture(scope="module")
def plain(tmp_path_factory):
    """{'plain_pd': fmu, 'plain_hang': fmu}: controllers of the controller interface not built by us."""
    from pythonfmu.builder import FmuBuilder

    out = tmp_path_factory.mktemp("plain3")
    return {n: Path(FmuBuilder.build_FMU(PLAIN / f"{n}.py", dest=out)) for n in ("plain_pd", "plain_hang")}


@pytest.fixture
def env_fmus(fmu_dir, monkeypatch):
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(fmu_dir))
    return fmu_dir


def _one_error(capsys, *needles) -> str:
    err = capsys.readouterr().err
    for n in needles:
        assert n in err, err
    return err


# =============================================================================================
# 1. an output never replaces an input
# =============================================================================================

def test_d01_output_never_overwrites_the_input(env_fmus, tmp_path, capsys):
    mine = _write(tmp_path / "mine.toml", SHORT)
    sweep = _write(tmp_path / "sw2.toml", "seeds = [1, 2]\n" + SHORT)
    before = {p: p.read_bytes() for p in (mine, sweep)}
    for argv, needle in ((["export-fmu", mine], "must be a .fmu file (the one argument given is taken as OUT"),
                         (["export-ssp", mine], "must be a .ssp file (the one argument given is taken as OUT"),
                         (["export-ssp", mine, mine], "must be a .ssp file"),
                         (["export-fmu", mine, mine], "must be a .fmu file"),
                         (["sweep", sweep, "--out", sweep], "is the input file")):
        assert main([str(a) for a in argv]) == 2
        _one_error(capsys, needle)
    ssp = tmp_path / "same.ssp"
    ssp.write_bytes(b"scenario?")
    assert main(["export-ssp", str(ssp), str(ssp)]) == 2      # the suffix fits: the input rule refuses it
    _one_error(capsys, "is the input file")
    assert {p: p.read_bytes() for p in (mine, sweep)} == before and ssp.read_bytes() == b"scenario?"


# =============================================================================================
# 2. every count has a limit
# =============================================================================================

def test_d02_compare_seeds_have_a_limit(tmp_path, capsys):
    assert main(["compare", "--controller", "pd", "--noise", "--seeds", "1000000000", "--duration", "10",
                 "--out", str(tmp_path / "c")]) == 2
    _one_error(capsys, "--seeds: 1000000000 must be an integer in [1, 10000]")
    assert not (tmp_path / "c").exists()


# =============================================================================================
# 3, 4, 8. signals: never an FMU failure, a partial table, 130/143, nothing left (subprocesses)
# =============================================================================================

def test_d03_a_signal_stops_sweep_serial_without_an_fmu_failure(fmu_dir, tmp_path):
    """Before: SIGINT at 5 s of a 200-run serial sweep -> all runs finished, run 33 'FMU ... fatal', rc 1."""
    spec = _write(tmp_path / "sw.toml", "n_seeds = 200\n" + NOISY)
    res = signal_command(["sweep", spec, "--serial", "--out", tmp_path / "t.csv", "--no-progress"], fmu_dir, tmp_path,
                         signal.SIGINT, 2.0)
    assert_clean_interrupt(*res, signal.SIGINT)
    rows = list(csv.DictReader(open(tmp_path / "t.csv")))
    status = [r["status"] for r in rows]
    assert len(rows) == 200 and "interrupted" in status and set(status) <= {"ok", "interrupted"}
    done = status.index("interrupted")
    assert set(status[done:]) == {"interrupted"}      # done in order, then the ones not done
    assert "not done" in res[2] and "interrupted by SIGINT" in res[2]


@pytest.mark.parametrize("dof", ["3", "6"])
def test_d03_a_signal_stops_reproduce_and_keeps_what_finished(fmu_dir, tmp_path, dof):
    """Before: --dof 6, SIGINT at 4 s -> "FMU 'observer6' ... fatal ... KeyboardInterrupt()", every run
    finished, report.md published with a 'failed' column, rc 1; --dof 3 --seeds 2: "internal error ...
    KeyboardInterrupt()" 22 s later."""
    argv = ["reproduce", "--dof", dof, "--out", tmp_path / "r"] + (["--seeds", "2"] if dof == "3" else [])
    res = signal_command(argv, fmu_dir, tmp_path, signal.SIGINT, 1.0)
    assert_clean_interrupt(*res, signal.SIGINT)
    out = tmp_path / "r"
    assert not (out / "report.md").exists()
    if (out / "interrupted.md").exists():                       # stopped in the runs (else: while importing)
        assert "interrupted by SIGINT" in (out / "interrupted.md").read_text()
        assert (out / "interrupted.csv").read_text().startswith(("job,status", "run,status"))


def test_d04_interop_on_ctrl_c_writes_the_importers_done(fmu_dir, tmp_path):
    """Before: a segfault (rc 139) in 2 of ~17 tries, a row 'failed: Failed to instantiate model', rc 0 four
    seconds later; never interop.csv. Now every foreign importer runs in a child of its own
    (pool.run_isolated): the signal reaches this process only, which kills the child."""
    scen = _write(tmp_path / "s.toml", "[run]\nduration = 60.0\n")
    res = signal_command(["interop", scen, "--out", tmp_path / "io"], fmu_dir, tmp_path, signal.SIGINT, 1.0)
    assert_clean_interrupt(*res, signal.SIGINT, grace=8.0)   # a foreign importer finishes its run first
    rows = list(csv.DictReader(open(tmp_path / "io" / "interop.csv")))
    status = [r["status"] for r in rows]
    assert "not run" in status and "failed" not in status, rows
    first = status.index("not run")
    assert set(status[first:]) <= {"not run", "skipped"}          # nothing ran after the signal
    assert all("interrupted by SIGINT" in r["note"] for r in rows if r["status"] == "not run")


def test_d05_interop_leaves_nothing_in_tmpdir(env_fmus, tmp_path, monkeypatch, capsys):
    """Before: every run left $TMPDIR/ecos_ssp_<uuid>/ (1.7 MB)."""
    import tempfile

    tmp = tmp_path / "t"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.setenv("TMPDIR", str(tmp))
    assert main(["interop", "--out", str(tmp_path / "io"), "--duration", "2"]) in (0, 1)
    assert os.environ["TMPDIR"] == str(tmp)
    assert leftovers(tmp) == [], leftovers(tmp)
    rows = list(csv.DictReader(open(tmp_path / "io" / "interop.csv")))
    assert len(rows) >= 10 and rows[0]["status"] == "ok"


def test_d05_a_hung_importer_costs_only_its_row_and_leaves_nothing(env_fmus, tmp_path, monkeypatch, capsys):
    """interop --step-timeout: an importer whose run hangs (here ecos, made to start a process and sleep) is
    killed with what it started when it used no CPU for the step timeout; its row says 'timeout', the
    others run; nothing is left in $TMPDIR and no process."""
    import tempfile

    from auvcosim.orchestrator.cosim import hosts

    tmp = tmp_path / "t"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.setenv("TMPDIR", str(tmp))
    pid_file = tmp_path / "sleeper.pid"

    def hang(*args, **kwargs):
        sleeper = subprocess.Popen(["sleep", "3600"])
        pid_file.write_text(str(sleeper.pid))
        time.sleep(3600)

    monkeypatch.setattr(hosts, "run_ecos_ssp", hang)
    t0 = time.monotonic()
    assert main(["interop", "--out", str(tmp_path / "io"), "--duration", "2", "--step-timeout", "2"]) == 1
    rows = {r["importer"]: r for r in csv.DictReader(open(tmp_path / "io" / "interop.csv"))}
    assert rows["ecos (SSP)"]["status"] == "timeout", rows["ecos (SSP)"]
    assert "step timeout of 2 s" in rows["ecos (SSP)"]["note"]
    assert float(rows["ecos (SSP)"]["wall_s"]) < 30 and time.monotonic() - t0 < 300
    assert {r["status"] for k, r in rows.items() if k != "ecos (SSP)"} <= {"ok", "skipped"}, rows
    assert "ecos (SSP)" in capsys.readouterr().err
    sleeper = int(pid_file.read_text())
    assert not Path(f"/proc/{sleeper}").exists() or "Z" in Path(f"/proc/{sleeper}/stat").read_text().split()[2]
    assert leftovers(tmp) == [], leftovers(tmp)


def test_run_isolated_gives_the_value_the_error_a_crash_or_the_interruption():
    """The child of pool.run_isolated: a value and an exception come back; a segfault in native code costs
    only the answer; a stop request kills the child and what it started at once."""
    import ctypes
    import threading

    from auvcosim.orchestrator.cosim import interrupt
    from auvcosim.orchestrator.cosim.pool import run_isolated

    assert run_isolated(lambda: {"x": [1.0, 2.0]}).result() == {"x": [1.0, 2.0]}
    with pytest.raises(KeyError, match="theta"):
        run_isolated(lambda: {}["theta"]).result()
    import faulthandler

    crash = run_isolated(lambda: (faulthandler.disable(), ctypes.string_at(0)))    # (no dump on the test's stderr)
    assert crash.status == "died" and crash.exitcode == -signal.SIGSEGV and "SIGSEGV" in crash.note
    pids = []

    def start_and_wait():
        sleeper = subprocess.Popen(["sleep", "3600"])
        os.write(w, f"{sleeper.pid}\n".encode())
        sleeper.wait()

    r, w = os.pipe()
    with interrupt.stop_on_signals():
        threading.Timer(1.0, interrupt.request_stop, ("SIGINT",)).start()
        t0 = time.monotonic()
        stopped = run_isolated(start_and_wait)
        waited = time.monotonic() - t0
    pids = [int(x) for x in os.read(r, 100).split()]
    os.close(r), os.close(w)
    assert stopped.status == "interrupted" and "SIGINT" in stopped.note and waited < 3.0
    assert pids and not Path(f"/proc/{pids[0]}").exists() or "Z" in Path(f"/proc/{pids[0]}/stat").read_text()


def test_stale_private_folders_of_dead_runs_are_removed_by_the_next_run(tmp_path):
    """A run killed by SIGKILL leaves its staging folder: the next output into the same place removes the
    folders of processes no longer alive, and only those."""
    from auvcosim.orchestrator.cosim.output import STAGING_PREFIX, OutputDir, publish_file

    dead = subprocess.Popen(["true"])
    dead.wait()
    for where in (tmp_path / "out", tmp_path):
        where.mkdir(exist_ok=True)
        (where / f"{STAGING_PREFIX}{dead.pid}-abc").mkdir()
        (where / f"{STAGING_PREFIX}{dead.pid}-abc" / "results.csv").write_text("half")
        (where / f"{STAGING_PREFIX}{os.getppid()}-live").mkdir()       # a live process's: kept
        (where / f"{STAGING_PREFIX}nopid").mkdir()                       # not ours to judge: kept
    with OutputDir(tmp_path / "out") as out:
        out.write("a.txt", lambda p: p.write_text("a"))
        out.commit()
    publish_file(tmp_path / "b.txt", lambda p: p.write_text("b"))
    for where in (tmp_path / "out", tmp_path):
        names = sorted(p.name for p in where.iterdir() if p.name.startswith(STAGING_PREFIX))
        assert names == [f"{STAGING_PREFIX}{os.getppid()}-live", f"{STAGING_PREFIX}nopid"], names
    assert (tmp_path / "out" / "a.txt").read_text() == "a" and (tmp_path / "b.txt").read_text() == "b"


def test_d05_kill_9_of_interop_leaves_no_process_and_the_next_run_removes_its_folder(fmu_dir, tmp_path, monkeypatch):
    """After kill -9 of interop while a foreign importer runs in its child: the child (and the C host) die
    with it; its private $TMPDIR stays (nobody could remove it) until the next interop starts."""
    import tempfile

    from auvcosim.orchestrator.auv.interop import private_tmpdir

    scen = _write(tmp_path / "s.toml", "[run]\nduration = 60.0\n")
    tmpdir = tmp_path / "tmpdir"
    proc = subprocess.Popen([sys.executable, "-m", "auvcosim.orchestrator.cli", "interop", str(scen), "--out",
                             str(tmp_path / "io")], env=cli_env(fmu_dir, tmpdir), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)

    def importer_running() -> bool:          # a foreign importer's child has made its folder
        return any(tmpdir.glob(f"auvcosim-interop-{proc.pid}-*/row-*"))

    deadline = time.monotonic() + 120
    while not importer_running() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert importer_running() and len(live_processes(tmpdir)) >= 2      # interop and its importer's child
    kill_and_wait_for_none_alive(proc, tmpdir)
    assert [p.name for p in tmpdir.glob("auvcosim-interop-*")], "the dead run's folder should still be there"
    monkeypatch.setattr(tempfile, "tempdir", str(tmpdir))
    with private_tmpdir() as mine:            # what the next interop does first
        assert [p for p in tmpdir.glob("auvcosim-interop-*")] == [mine]
    assert leftovers(tmpdir) == [], leftovers(tmpdir)


def test_hil_study_on_sigterm_writes_the_runs_done_marked_interrupted(fmu_dir, tmp_path):
    """hil-study under the one interruption rule: SIGTERM while runs are under way -> 143 within seconds,
    hil.csv with the runs that finished and the '# interrupted' line, no report, nothing left."""
    out = tmp_path / "hil"
    out.mkdir()
    (out / "report.md").write_text("previous")
    res = signal_command(["hil-study", "--out", out, "--duration", "30", "--workers", "2"], fmu_dir, tmp_path,
                         signal.SIGTERM, 1.0)
    assert_clean_interrupt(*res, signal.SIGTERM)
    mark = (out / "hil.csv").read_text().splitlines()[0]
    assert mark.startswith("# interrupted by SIGTERM: ") and "runs finished; not done: runs " in mark, mark
    assert (out / "report.md").read_text() == "previous"


def test_d08_kill_9_of_the_parent_takes_the_hung_workers_with_it(fmu_dir, plain, tmp_path):
    """Before: after kill -9 of compare, the hung worker and the resource tracker stayed alive."""
    tmpdir = tmp_path / "tmpdir"
    proc = subprocess.Popen([sys.executable, "-m", "auvcosim.orchestrator.cli", "compare", "--controller", "pd",
                             "--controller", f"hang={plain['plain_hang']}", "--duration", "20", "--workers", "2",
                             "--out", str(tmp_path / "c")], env=cli_env(fmu_dir, tmpdir),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    def hung() -> bool:       # a worker has loaded the hanging controller (it sleeps from t = 2 s)
        return loaded(tmpdir, "PlainHang")

    deadline = time.monotonic() + 90
    while not hung() and time.monotonic() < deadline:
        time.sleep(0.1)
    time.sleep(1.0)
    assert hung() and len(live_processes(tmpdir)) >= 3           # parent, resource tracker, workers
    kill_and_wait_for_none_alive(proc, tmpdir)


def test_d08_a_hanging_fmu_costs_only_its_run_in_compare_and_sweep(env_fmus, plain, tmp_path, capsys):
    """Before: compare and sweep had no --step-timeout and froze on a hung FMU."""
    rc = main(["compare", "--controller", "pd", "--controller", f"hang={plain['plain_hang']}", "--duration", "10",
               "--workers", "1", "--step-timeout", "2", "--out", str(tmp_path / "c")])
    err = capsys.readouterr().err
    assert rc == 1 and "hang (seed None): timeout" in err and "did not return within the step timeout of 2 s" in err
    assert "pd" in (tmp_path / "c" / "compare.csv").read_text()
    spec = _write(tmp_path / "sw.toml", f'[grid]\n"run.duration" = [10.0]\n[components.controller]\n'
                                        f'fmu = "{plain["plain_hang"]}"\n')
    assert main(["sweep", str(spec), "--serial", "--step-timeout", "2", "--out", str(tmp_path / "s.csv")]) == 1
    rows = list(csv.DictReader(open(tmp_path / "s.csv")))
    assert rows[0]["status"] == "timeout" and "'controller'" in rows[0]["error"]


# =============================================================================================
# 6, 7. reproduce --dof 6 and compare: arguments checked, output checked and locked
# =============================================================================================

def test_d06_reproduce_dof6_checks_its_arguments_and_output(tmp_path, capsys):
    afile = _write(tmp_path / "afile", "keep")
    for argv, needle in ((["--seeds", "0"], "--seeds: 0 must be"), (["--seeds", "-1"], "--seeds: -1 must be"),
                         (["--seeds", "100000"], "--seeds: 100000 must be"), (["--workers", "0"], "--workers: 0"),
                         (["--workers", "-3"], "--workers: -3"),
                         (["--out", str(afile)], "is an existing file")):
        assert main(["reproduce", "--dof", "6", "--out", str(tmp_path / "r"), *argv]) == 2
        _one_error(capsys, needle)
    assert not (tmp_path / "r").exists() and afile.read_text() == "keep"
    with OutputDir(tmp_path / "busy"):
        assert main(["reproduce", "--dof", "6", "--out", str(tmp_path / "busy")]) == 2
    _one_error(capsys, f"in use by another auv-cosim run (pid {os.getpid()})")


def test_d07_compare_out_is_checked_and_locked(env_fmus, tmp_path, capsys):
    afile = _write(tmp_path / "afile", "keep")
    for out, needle in ((afile, "is an existing file"), ("/proc/cx", "is not writable")):
        assert main(["compare", "--controller", "pd", "--duration", "5", "--out", str(out)]) == 2
        _one_error(capsys, needle)
    with OutputDir(tmp_path / "busy"):
        assert main(["compare", "--controller", "pd", "--duration", "5", "--out", str(tmp_path / "busy")]) == 2
    _one_error(capsys, "in use by another auv-cosim run")
    assert afile.read_text() == "keep" and not (tmp_path / "busy" / "compare.csv").exists()


# =============================================================================================
# 9-13. build-fmus and validate
# =============================================================================================

def test_d09_a_scenario_build_is_refused_in_the_default_fmu_folder(env_fmus, tmp_path, capsys):
    scen = _write(tmp_path / "s.toml", SHORT)
    assert main(["build-fmus", "--scenario", str(scen), "--out", str(env_fmus)]) == 2
    _one_error(capsys, "is the default FMU folder")


def test_d10_scenario_builds_refuse_fmi3_and_source(env_fmus, tmp_path, capsys):
    scen = _write(tmp_path / "s.toml", SHORT)
    assert main(["build-fmus", "--scenario", str(scen), "--out", str(tmp_path / "b"), "--fmi", "3",
                 "--source", str(PLAIN)]) == 2
    _one_error(capsys, "--fmi 3 is not available with it", "--source cannot be combined with it")
    assert not (tmp_path / "b").exists()


def test_d11_a_scenario_with_33_waypoints_is_refused_before_building(env_fmus, tmp_path, capsys):
    pts = ", ".join(f"[{10.0 * k}, 0.0]" for k in range(33))
    scen = _write(tmp_path / "s.toml", f"[guidance]\nwaypoints = [{pts}]\n")
    assert main(["build-fmus", "--scenario", str(scen), "--out", str(tmp_path / "b")]) == 2
    err = _one_error(capsys, "33 way-points", "at most 32")
    assert "internal error" not in err and not list((tmp_path / "b").glob("*.fmu"))


def test_d12_a_source_that_does_not_compile_is_bad_input(tmp_path, capsys):
    src = tmp_path / "broken"
    src.mkdir()
    _write(src / "slave.py", (PLAIN / "plain_pd.py").read_text() + "\ndef oops(:\n")
    assert main(["build-fmus", "--source", str(src), "--out", str(tmp_path / "b")]) == 2
    err = _one_error(capsys, "does not compile")
    assert "internal error" not in err


def test_d13_an_fmu_built_from_an_oddly_named_folder_validates(tmp_path, capsys):
    """Before: "the build record's slave module 'fmu_ünï____…' is not the module of its source hash" (the
    builder sanitised the name, the check did not: one rule now, fmus/record.py:slave_module_name)."""
    import shutil

    from auvcosim.fmus.build import FMUS_ROOT

    src = tmp_path / "ünï %#"
    shutil.copytree(FMUS_ROOT / "guidance", src, ignore=shutil.ignore_patterns("*.csv", "__pycache__"))
    assert main(["build-fmus", "--source", str(src), "--out", str(tmp_path / "b")]) == 0
    fmu = next((tmp_path / "b").glob("*.fmu"))
    capsys.readouterr()
    assert main(["validate", str(fmu)]) == 0, capsys.readouterr().err


# =============================================================================================
# 14. interop with a controller of one's own
# =============================================================================================

def test_d14_interop_with_a_foreign_controller_asks_only_for_its_signals(env_fmus, plain, tmp_path, capsys):
    """Before: 7 importers 'failed' with KeyError: 'theta_hat[1]'."""
    scen = _write(tmp_path / "s.toml", f'[run]\nduration = 2.0\n[components.controller]\nfmu = "{plain["plain_pd"]}"\n')
    main(["interop", str(scen), "--out", str(tmp_path / "io")])
    rows = list(csv.DictReader(open(tmp_path / "io" / "interop.csv")))
    assert not [r for r in rows if "theta_hat" in r["note"]], rows
    assert rows[0]["status"] == "ok" and rows[1]["status"] == "ok"


# =============================================================================================
# 15, 16. modes and bad output paths
# =============================================================================================

def test_d15_published_files_get_the_umask_mode(env_fmus, tmp_path, capsys):
    old = os.umask(0o022)
    try:
        spec = _write(tmp_path / "sw.toml", "seeds = [1]\n" + SHORT)
        assert main(["sweep", str(spec), "--serial", "--out", str(tmp_path / "x.csv")]) == 0
        assert main(["export-ssp", str(tmp_path / "x.ssp")]) == 0
    finally:
        os.umask(old)
    for name in ("x.csv", "x.ssp"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o644, name


def test_d16_bad_output_paths_are_refused_before_any_work_and_name_no_temporary(env_fmus, tmp_path, capsys):
    afile = _write(tmp_path / "afile", "keep")
    scen = _write(tmp_path / "s.toml", SHORT)
    spec = _write(tmp_path / "sw.toml", "seeds = [1, 2]\n" + SHORT)
    cases = ((["mission", "--duration", "10", "--json", "/proc/x.json"], "is not writable"),
             (["sweep", spec, "--out", "/proc/x.csv"], "is not writable"),
             (["export-ssp", scen, "/proc/x.ssp"], "is not writable"),
             (["export-fmu", scen, "/proc/x.fmu"], "is not writable"),
             (["build-fmus", "--out", afile], "is an existing file"),
             (["interop", "--out", afile], "is an existing file"),
             (["export-fmu", scen, ""], "is empty"))
    for argv, needle in cases:
        assert main([str(a) for a in argv]) == 2, argv
        captured = capsys.readouterr()
        assert needle in captured.err and ".tmp" not in captured.err and captured.err.count("\n") == 1, captured.err
        assert "in-process mission" not in captured.out                 # refused before the mission ran
    assert afile.read_text() == "keep"


# =============================================================================================
# 17-19. options checked up front; pipes
# =============================================================================================

def test_d17_interop_tolerance_is_checked_up_front(tmp_path, capsys):
    for value in ("-1", "nan", "inf"):
        assert main(["interop", "--tolerance", value, "--out", str(tmp_path / "io")]) == 2
        _one_error(capsys, f"--tolerance: {value} must be a finite number")
        assert not (tmp_path / "io").exists()


def test_d18_a_pipe_closed_by_head_is_not_an_error(fmu_dir, tmp_path):
    """Before: ``mission --duration 10 | head -1`` -> "error: Broken pipe", rc 1."""
    cmd = f"{sys.executable} -m auvcosim.orchestrator.cli mission --duration 10 | head -1; echo rc=${{PIPESTATUS[0]}}"
    res = subprocess.run(["bash", "-c", cmd], capture_output=True, text=True, env=cli_env(fmu_dir, tmp_path / "t"),
                         timeout=120)
    assert res.stdout.startswith("in-process mission") and "rc=0" in res.stdout, res
    assert "Broken pipe" not in res.stderr and "Traceback" not in res.stderr, res.stderr



def test_d18_interop_and_sweep_finish_their_work_when_stdout_is_closed(env_fmus, tmp_path, monkeypatch, capsys):
    """Before: ``interop ... | head -1`` aborted the whole run with an empty --out."""
    spec = _write(tmp_path / "sw.toml", "seeds = [1, 2]\n" + SHORT)
    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    assert main(["sweep", str(spec), "--serial"]) == 0        # the table goes to stdout: dropped, rc 0
    assert main(["interop", "--out", str(tmp_path / "io"), "--duration", "2"]) in (0, 1)
    rows = list(csv.DictReader(open(tmp_path / "io" / "interop.csv")))
    assert len(rows) >= 10 and "Broken pipe" not in capsys.readouterr().err


def test_d19_realtime_factor_must_be_finite_and_positive(tmp_path, capsys):
    for value in ("0", "inf", "nan", "-2"):
        assert main(["run", "--realtime", value, "--out", str(tmp_path / "r")]) == 2
        _one_error(capsys, f"--realtime: {value} must be a finite number in (0, 1e+06]")


# =============================================================================================
# 20. the minor ones
# =============================================================================================

def test_d20_seed_and_position_noise_need_noise(capsys):
    for argv in (["--seed", "3"], ["--position-noise", "1.0"], ["--seed", "0", "--position-noise", "0"]):
        assert main(["mission", "--duration", "5", *argv]) == 2
        _one_error(capsys, "need", "--noise")


def test_d20_a_step_timeout_reports_the_wall_time_it_took(env_fmus, plain, tmp_path, capsys):
    import json

    scen = _write(tmp_path / "s.toml", f'[run]\nduration = 10.0\n[components.controller]\nfmu = "{plain["plain_hang"]}"\n')
    assert main(["run", str(scen), "--step-timeout", "1.5", "--out", str(tmp_path / "r")]) == 1
    meta = json.loads((tmp_path / "r" / "indices.json").read_text())
    assert meta["status"] == "timeout" and meta["wall_time_s"] >= 1.5


def test_d20_compare_error_lines_keep_the_fmus_log_line():
    from auvcosim.orchestrator.cosim.errors import FMUCallError
    from auvcosim.orchestrator.study.compare import error_line

    err = FMUCallError("controller", "fmi2DoStep", 3, 12.5, log=["[error] theta_hat[3] = nan: the update diverged"])
    line = error_line(err)
    assert "fmi2DoStep" in line and "FMU log: [error] theta_hat[3] = nan" in line and "\n" not in line


def test_d20_the_smaller_messages(env_fmus, tmp_path, capsys):
    ctl = tmp_path / "ctl"
    ctl.mkdir()
    assert main(["compare", "--controller", f"c={ctl}", "--duration", "5", "--out", str(tmp_path / "c")]) == 2
    _one_error(capsys, "is a folder, not an FMU file")
    adir = tmp_path / "adir.fmu"
    adir.mkdir()
    assert main(["export-fmu", str(_write(tmp_path / "s.toml", SHORT)), str(adir)]) == 2
    _one_error(capsys, "is a folder")
    assert not list(adir.iterdir())
    assert main(["interop", "--duration", "0", "--out", str(tmp_path / "io")]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "--duration: 0 must be" in captured.err
    spec = _write(tmp_path / "self.toml", 'base = "self.toml"\nseeds = [1]\n')
    assert main(["sweep", str(spec)]) == 2
    err = _one_error(capsys, "names this sweep file itself")
    assert "unknown top-level key" not in err
