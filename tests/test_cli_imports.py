"""The command line imports what a command runs, when it runs: the help, the version and a command refused for
bad input import none of scipy, matplotlib, fmpy or dask (checked in a fresh interpreter's sys.modules, not by
timing; the bench reports the time as cli_startup_s)."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

HEAVY = ("scipy", "matplotlib", "fmpy", "dask", "distributed", "pythonfmu", "pythonfmu3", "lxml")
# runs main(argv) the way the console script does and reports the exit status and the heavy modules loaded
DRIVER = """
import json, sys
from auvcosim.orchestrator.cli import main
try:
    rc = main(sys.argv[1:])
except SystemExit as exc:
    rc = exc.code
heavy = sorted({m.split('.')[0] for m in sys.modules} & set(%r))
print(json.dumps({"rc": rc, "heavy": heavy, "numpy": "numpy" in sys.modules}), file=sys.__stderr__)
""" % (HEAVY,)


def _run(*argv, cwd=None):
    proc = subprocess.run([sys.executable, "-c", DRIVER, *map(str, argv)], capture_output=True, text=True,
                          timeout=120, cwd=cwd)
    return json.loads(proc.stderr.strip().splitlines()[-1]), proc


@pytest.mark.parametrize("argv,rc", [
    (("--help",), 0),
    (("--version",), 0),
    (("run", "--help"), 0),
    (("mission", "--case", "nonsense"), 2),
    (("run", "no-such-scenario.toml"), 2),
    (("export-ssp", "no-such-scenario.toml", "out.ssp"), 2),
])
def test_no_heavy_import(argv, rc, tmp_path):
    report, proc = _run(*argv, cwd=tmp_path)
    assert report["rc"] == rc, proc.stderr
    assert report["heavy"] == [], f"auv-cosim {' '.join(argv)} imported {report['heavy']}"


@pytest.mark.parametrize("argv,rc", [
    (("--help",), 0),
    (("--version",), 0),
    (("run", "no-such-scenario.toml"), 2),
    (("export-ssp", "no-such-scenario.toml", "out.ssp"), 2),
])
def test_the_front_door_imports_no_numpy(argv, rc, tmp_path):
    """The top-level help and version declare no command's options, and a scenario file that is not there
    is refused before the models load: none of these imports numpy (~0.15 s of a 0.3 s budget)."""
    report, proc = _run(*argv, cwd=tmp_path)
    assert report["rc"] == rc, proc.stderr
    assert report["numpy"] is False, f"auv-cosim {' '.join(argv)} imported numpy"


def test_a_scenario_with_faults_is_refused_without_heavy_imports(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[controller]\nlaw = "lqr"\nK_D = -1\n[guidance]\nrho0 = 0\n[colour]\nx = 1\n')
    report, proc = _run("run", bad, "--out", tmp_path / "out")
    assert report["rc"] == 2 and report["heavy"] == [], (report, proc.stderr)
    for fault in ("lqr", "K_D", "rho0", "colour"):
        assert fault in proc.stderr
    assert not (tmp_path / "out").exists()


def test_version_is_the_installed_distributions():
    from importlib.metadata import version

    _, proc = _run("--version")
    assert proc.stdout.strip() == f"auv-cosim {version('auv-cosim')}"


def test_deferred_arguments_are_declared_for_their_command_and_its_help(capsys):
    """bench, sweep and compare declare their options in their own modules; the parser adds them when used."""
    from auvcosim.orchestrator.cli import build_parser

    args = build_parser().parse_args(["compare", "--controller", "pd", "--seeds", "3"])
    assert args.controller == ["pd"] and args.seeds == 3
    assert build_parser().parse_args(["bench", "--no-sweep"]).no_sweep
    with pytest.raises(SystemExit):
        build_parser().parse_args(["sweep", "--help"])
    assert "--workers" in capsys.readouterr().out


@pytest.mark.parametrize("module", ["auvcosim.orchestrator.auv.sweep_task", "auvcosim.orchestrator.study.compare",
                                    "auvcosim.orchestrator.study.hil", "auvcosim.orchestrator.study.reproduce"])
def test_a_pool_workers_task_module_imports_no_scipy_or_matplotlib(module):
    """What every spawned worker of sweep, compare, hil-study and reproduce imports before its first run: the
    statistics (scipy.stats), the analyses (scipy.linalg, scipy.optimize) and the plots stay in the parent."""
    code = (f"import sys, json; import {module}; "
            "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules} & {'scipy', 'matplotlib', 'dask', "
            "'distributed'})))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == [], f"{module} imported them"
