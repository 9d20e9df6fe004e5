"""The reliability matrix over every sub-command of ``auv-cosim`` (issue 25).

``MATRIX`` has one row per sub-command of the parser; a command the parser has and the matrix lacks
fails :func:`test_every_command_is_in_the_matrix` -- **adding a command: add its row here** (what it
writes, its input, whether it runs co-simulations, the arguments of a minimal call). The cells:

* output: ``--out`` (or the command's output argument) an existing file, the input file itself, a folder
  in a read-only folder, a path under /proc -- refused (exit 2, one line, nothing written) before any
  work, or for a file output an existing file is replaced atomically;
* numeric flags (enumerated from the parser): 0, -1, nan, inf, 1e300 -- refused at parse time (exit 2,
  the flag, the value and the range named) unless ``ACCEPTED`` lists the value;
* a pipe closed by the reader: the command finishes, its exit status is its own;
* a hanging FMU: every command that runs co-simulations has ``--step-timeout`` (the runs are in
  tests/auv/test_reliability_round3.py::test_d08_* and tests/cosim/test_reliability.py);
* SIGINT / SIGTERM at a random time after start: ``SIGNAL_CELLS`` (one try each here; set
  ``AUVCOSIM_SLOW_TESTS=1`` for five); their SIGINT twins are in tests/auv/test_reliability_round3.py.

The read-only folder: as root a folder's mode does not stop writes, so the test mounts a read-only
tmpfs when it can (root with ``mount``), else (root without mount) it makes ``os.access`` deny that
folder -- the check the command makes first -- and says so in the test's id; as another user it uses
a folder of mode 0555. :func:`render_matrix` is the table in docs/reliability.md (kept equal by
:func:`test_the_docs_show_this_matrix`).
"""
from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from auvcosim.orchestrator.cli import build_parser, main
from signal_helpers import ClosedPipe, assert_clean_interrupt, signal_command

ROOT = Path(__file__).resolve().parents[2]
SHORT = "[run]\nduration = 5.0\n"
SLOW = os.environ.get("AUVCOSIM_SLOW_TESTS") == "1"


@dataclass(frozen=True)
class Row:
    """How one command is covered.

    out        : (how the output is given: an option like "--out" or "POS" for a positional, "dir"|"file"),
                 or None when the command writes nothing the user names
    input      : how its input file is given ("POS", "--scenario", "SPEC"...), or None
    runs       : "many" (runs many co-simulations: interruption rule, --step-timeout), "one", or None
    argv       : a minimal call, without the output; "{scenario}", "{spec}", "{fmu}" are filled in
    pipe       : "run" -- the pipe cell is run here (cheap), else why it is not
    note       : shown in the docs' matrix
    """

    out: tuple | None
    input: str | None
    runs: str | None
    argv: tuple
    pipe: str = "run"
    note: str = ""
    file_suffix: str = ""


MATRIX = {
    "mission": Row(("--json", "file"), None, None, ("mission", "--duration", "5", "--case", "pd"),
                   file_suffix=".json", note="in-process; --seed/--position-noise need --noise"),
    "build-fmus": Row(("--out", "dir"), "--scenario", None, ("build-fmus",), pipe="not run: builds FMUs (s)",
                      note="--scenario: not into the default folder, not with --fmi 3 / --source"),
    "export-fmu": Row(("POS", "file"), "POS", None, ("export-fmu", "{scenario}"), pipe="not run: builds a container",
                      file_suffix=".fmu", note="OUT must end in .fmu"),
    "export-ssp": Row(("POS", "file"), "POS", None, ("export-ssp", "{scenario}"), file_suffix=".ssp",
                      note="OUT must end in .ssp"),
    "interop": Row(("--out", "dir"), "POS", "many", ("interop", "{scenario}", "--duration", "2"),
                   pipe="tests/auv/test_reliability_round3.py::test_d18_interop_and_sweep_finish_their_work_when_stdout_is_closed",
                   note="each foreign importer in a child of its own: a signal kills it, a hang costs its row"),
    "run": Row(("--out", "dir"), "POS", "one", ("run", "{scenario}")),
    "reproduce": Row(("--out", "dir"), None, "many", ("reproduce",), pipe="not run: 17 s; the same stdout wrapper"),
    "bench": Row(None, None, None, ("bench",), pipe="not run: minutes of measurements; the same stdout wrapper",
                 note="a measurement: no output path, no --step-timeout (it times the runs)"),
    "sweep": Row(("--out", "file"), "SPEC", "many", ("sweep", "{spec}", "--serial"), file_suffix=".csv"),
    "compare": Row(("--out", "dir"), "--scenario", "many", ("compare", "--controller", "pd", "--duration", "5",
                                                           "--scenario", "{scenario}"),
                   pipe="not run: a process pool; the same stdout wrapper"),
    "cache": Row(None, None, None, ("cache", "path")),
    "serve": Row(("--out", "dir"), None, None, ("serve", "--port", "7999", "--allow-remote"),
                 pipe="not run: a server", note="checks --allow-remote and --out before the booter starts"),
    "hil-study": Row(("--out", "dir"), None, "many", ("hil-study", "--duration", "5"),
                     pipe="not run: a grid of runs; the same stdout wrapper",
                     note="interrupted: hil.csv of the runs done (marked), no figures or report"),
    "validate": Row(None, "POS", None, ("validate", "{fmu}")),
}

#: numeric values a flag accepts among (0, -1, nan, inf, 1e300); every other is refused by the parser
ACCEPTED = {("mission", "--seed"): {"0"}, ("mission", "--position-noise"): {"0"}, ("interop", "--tolerance"): {"0"}}
VALUES = ("0", "-1", "nan", "inf", "1e300")
#: commands that run co-simulations but have no --step-timeout, and why (shown in the docs)
NO_STEP_TIMEOUT = {"bench": "it measures the runs' time"}
#: (command, signal): the signal cells run here (their SIGINT twins for sweep --serial, reproduce and interop
#: are in tests/auv/test_reliability_round3.py)
SIGNAL_CELLS = {
    ("compare", "SIGINT"): ("compare", "--controller", "pd", "--controller", "dcal_adaptive", "--noise", "--seeds",
                            "20", "--duration", "400", "--out", "{out}"),
    ("compare", "SIGTERM"): ("compare", "--controller", "pd", "--noise", "--seeds", "20", "--duration", "400",
                             "--out", "{out}"),
    ("sweep", "SIGTERM"): ("sweep", "{spec200}", "--out", "{out}.csv", "--no-progress"),
    ("reproduce", "SIGTERM"): ("reproduce", "--seeds", "2", "--out", "{out}"),
    ("reproduce --dof 6", "SIGTERM"): ("reproduce", "--dof", "6", "--out", "{out}"),
    ("interop", "SIGTERM"): ("interop", "{scenario60}", "--out", "{out}"),
}


def _subparsers() -> dict:
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, __import__("argparse")._SubParsersAction))
    for sub in action.choices.values():
        sub.format_help()                    # declares the deferred options (compare, sweep, bench)
    return action.choices


def numeric_flags(sub) -> list[str]:
    """The options of a sub-parser that take a number (argparse's int/float or the limits' parsers)."""
    return [a.option_strings[0] for a in sub._actions
            if a.option_strings and a.nargs != 0 and getattr(a.type, "__name__", "") in ("int", "float", "integer",
                                                                                        "number")]


def render_matrix() -> str:
    """The matrix as the Markdown table of docs/reliability.md."""
    subs = _subparsers()
    lines = ["| command | output: existing file / the input / read-only folder / /proc | numeric flags at "
             "0, -1, nan, inf, 1e300 | SIGINT, SIGTERM | hanging FMU | pipe closed | note |",
             "|---|---|---|---|---|---|---|"]
    for name in sorted(MATRIX):
        row = MATRIX[name]
        if row.out is None:
            out = "writes no named output"
        else:
            first = ("exit 2" if row.out[1] == "dir" else "replaced atomically"
                     + (" (not run here: a 10 s build)" if name == "export-fmu" else ""))
            out = f"{first} / " + ("exit 2" if row.input else "no input") + " / exit 2 / exit 2"
        flags = numeric_flags(subs[name])
        nums = ", ".join(f"`{f}`" + (f" (accepts {', '.join(sorted(ACCEPTED[(name, f)]))})"
                                     if (name, f) in ACCEPTED else "") for f in flags) or "none"
        nums = (nums + ": exit 2") if flags else nums
        if row.runs == "many":
            sig = "partial table marked interrupted, 130 / 143, nothing left"
        elif row.runs == "one":
            sig = "rows kept, 130 / 143"
        else:
            sig = "130 / 143, no traceback"
        if name in NO_STEP_TIMEOUT:
            hang = f"no `--step-timeout` ({NO_STEP_TIMEOUT[name]})"
        elif row.runs:
            hang = "`--step-timeout`: only that run, named"
        else:
            hang = "runs no FMU" if name != "validate" else "loads, does not step"
        pipe = "finishes, own exit status" + ("" if row.pipe == "run" else f" ({row.pipe.split(':')[0]})")
        lines.append(f"| `{name}` | {out} | {nums} | {sig} | {hang} | {pipe} | {row.note} |")
    return "\n".join(lines) + "\n"


# =============================================================================================
# the table covers the parser
# =============================================================================================

def test_every_command_is_in_the_matrix():
    assert set(_subparsers()) == set(MATRIX), "add the new command's row to MATRIX (and its cells' expectations)"


def test_every_command_that_runs_cosimulations_takes_a_step_timeout():
    subs = _subparsers()
    for name, row in MATRIX.items():
        if row.runs and name not in NO_STEP_TIMEOUT:
            assert "--step-timeout" in {o for a in subs[name]._actions for o in a.option_strings}, name


def test_the_docs_show_this_matrix():
    text = (ROOT / "docs" / "reliability.md").read_text()
    assert render_matrix() in text, "regenerate the matrix in docs/reliability.md: python -c " \
        "'import tests.test_command_matrix as m; print(m.render_matrix())'"


# =============================================================================================
# fixtures
# =============================================================================================

@pytest.fixture(scope="module")
def fmu_dir(built_fmus):
    return Path(built_fmus["plant"]).parent


@pytest.fixture
def files(tmp_path, fmu_dir, monkeypatch):
    monkeypatch.setenv("AUVCOSIM_FMU_DIR", str(fmu_dir))
    monkeypatch.chdir(tmp_path)
    scen = tmp_path / "s.toml"
    scen.write_text(SHORT)
    spec = tmp_path / "sw.toml"
    spec.write_text("seeds = [1]\n" + SHORT)
    return {"scenario": str(scen), "spec": str(spec), "fmu": str(Path(fmu_dir) / "guidance.fmu")}


def _argv(row: Row, files: dict, out=None, input_path=None) -> list[str]:
    argv = [a.format(**files) for a in row.argv]
    if input_path is not None:
        argv = [input_path if a in (files["scenario"], files["spec"]) else a for a in argv]
    if out is not None:
        if row.out[0] == "POS":
            argv.append(str(out))
        else:
            argv += [row.out[0], str(out)]
    return argv


@pytest.fixture(scope="module")
def read_only(tmp_path_factory):
    """(a read-only folder, how: 'mount' | 'mode' | 'access')."""
    folder = tmp_path_factory.mktemp("ro")
    if os.geteuid() != 0:
        folder.chmod(0o555)
        yield folder, "mode"
        folder.chmod(0o755)
        return
    if shutil.which("mount") and subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(folder)],
                                                capture_output=True).returncode == 0:
        yield folder, "mount"
        subprocess.run(["umount", str(folder)], capture_output=True)
        return
    yield folder, "access"


def _writers():
    return sorted(n for n, r in MATRIX.items() if r.out is not None)


# =============================================================================================
# output cells (in-process: refused before any work)
# =============================================================================================

def _refused(argv, capsys, needle: str) -> None:
    assert main(argv) == 2, argv
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and ".tmp" not in err, err


@pytest.mark.parametrize("name", [n for n in _writers() if n != "export-fmu"])   # export-fmu: a 10 s build
def test_out_an_existing_file(name, files, tmp_path, capsys):
    row = MATRIX[name]
    afile = tmp_path / f"afile{row.file_suffix}"
    afile.write_text("keep")
    if row.out[1] == "dir":
        _refused(_argv(row, files, afile), capsys, "is an existing file")
        assert afile.read_text() == "keep"
    else:                                                       # replaced atomically, at the end
        assert main(_argv(row, files, afile)) == 0
        assert afile.read_bytes() != b"keep" and afile.stat().st_size > 4
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".auv-cosim")]


@pytest.mark.parametrize("name", sorted(n for n in _writers() if MATRIX[n].input))
def test_out_the_input_file_itself(name, files, tmp_path, capsys):
    row = MATRIX[name]
    src = tmp_path / f"in{row.file_suffix or '.toml'}"
    src.write_text((tmp_path / ("sw.toml" if row.input == "SPEC" else "s.toml")).read_text())
    before = src.read_bytes()
    argv = _argv(row, files, src, input_path=str(src))
    if name == "build-fmus":
        argv = ["build-fmus", "--scenario", str(src), "--out", str(src)]
    assert main(argv) == 2, argv
    err = capsys.readouterr().err
    assert ("is the input file" in err or "is an existing file" in err) and err.count("\n") == 1, err
    assert src.read_bytes() == before


@pytest.mark.parametrize("name", _writers())
def test_out_in_a_read_only_folder(name, files, read_only, capsys, monkeypatch):
    folder, how = read_only
    row = MATRIX[name]
    if how == "access":          # root without mount: the first check the command makes is os.access
        real = os.access
        monkeypatch.setattr(os, "access", lambda p, m, **kw: False if Path(p) == folder else real(p, m, **kw))
    target = folder / ("sub" if row.out[1] == "dir" else f"x{row.file_suffix}")
    _refused(_argv(row, files, target), capsys, "is not writable")
    assert not target.exists()


@pytest.mark.parametrize("name", _writers())
def test_out_under_proc(name, files, capsys):
    row = MATRIX[name]
    target = Path("/proc") / ("auvcosim-x" if row.out[1] == "dir" else f"auvcosim-x{row.file_suffix}")
    _refused(_argv(row, files, target), capsys, "is not writable")


# =============================================================================================
# numeric flags (parse time)
# =============================================================================================

def _numeric_cells():
    subs = _subparsers()
    return [(name, flag) for name in sorted(MATRIX) for flag in numeric_flags(subs[name])]


@pytest.mark.parametrize("name,flag", _numeric_cells())
def test_numeric_flag_values(name, flag, files, tmp_path, capsys):
    row = MATRIX[name]
    for value in VALUES:
        argv = _argv(row, files) + [f"{flag}={value}"]
        if value in ACCEPTED.get((name, flag), ()):
            build_parser().parse_args(argv)            # accepted: parsing is enough (nothing is run here)
            continue
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert f"argument {flag}" in err and value in err, err
    assert not [p for p in tmp_path.iterdir() if p.name not in ("s.toml", "sw.toml")]


def test_accepted_values_are_flags_of_the_parser():
    cells = set(_numeric_cells())
    assert set(ACCEPTED) <= cells


# =============================================================================================
# pipe closed by the reader (in-process: every write raises BrokenPipeError)
# =============================================================================================


@pytest.mark.parametrize("name", sorted(n for n, r in MATRIX.items() if r.pipe == "run"))
def test_a_closed_pipe(name, files, tmp_path, monkeypatch, capsys):
    row = MATRIX[name]
    argv = _argv(row, files, tmp_path / f"r{row.file_suffix}" if row.out else None)
    monkeypatch.setattr(sys, "stdout", ClosedPipe())
    assert main(argv) == 0, capsys.readouterr().err
    assert "Broken pipe" not in capsys.readouterr().err
    if name == "run":
        assert (tmp_path / "r" / "results.csv").is_file()


# =============================================================================================
# signals at a random time after start (subprocesses)
# =============================================================================================

@pytest.mark.parametrize("cell", sorted(SIGNAL_CELLS), ids=lambda c: f"{c[0]}-{c[1]}")
def test_a_signal_at_a_random_time(cell, fmu_dir, tmp_path):
    name, signame = cell
    sig = getattr(signal, signame)
    (tmp_path / "s60.toml").write_text("[run]\nduration = 60.0\n")
    (tmp_path / "sw200.toml").write_text('n_seeds = 200\n[run]\nduration = 20.0\n[controller]\nlaw = "dcal"\n')
    rng = random.Random(f"{name}{signame}")
    for k in range(5 if SLOW else 1):
        run = tmp_path / f"try{k}"
        run.mkdir()
        argv = [a.format(out=run / "out", spec200=tmp_path / "sw200.toml", scenario60=tmp_path / "s60.toml")
                for a in SIGNAL_CELLS[cell]]
        res = signal_command(argv, fmu_dir, run, sig, rng.uniform(0.2, 2.0))
        assert_clean_interrupt(*res, sig, grace=8.0)
        err = res[2]
        assert "interrupted" in err
        out = run / "out"
        if out.is_dir() and any(out.iterdir()):
            names = {p.name for p in out.iterdir()}
            marked = [n for n in names if n in ("interrupted.md", "compare.md", "interop.csv")]
            assert marked or names <= {".auv-cosim.lock"}, names
        if Path(f"{out}.csv").exists():
            assert "interrupted" in Path(f"{out}.csv").read_text()
