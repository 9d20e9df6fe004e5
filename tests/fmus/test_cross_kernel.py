"""What another CPU sees: the cross-check references regenerated under other OpenBLAS kernels and numpy
SIMD dispatch settings, each in its own process (the kernel and the dispatch are chosen at load time).

A CPU unlike the one that wrote the committed files rounds some last bits differently (OpenBLAS picks
its kernel by CPU, numpy its SIMD loops). On this machine the same happens when a process is told to use
another kernel (``OPENBLAS_CORETYPE``) or to leave numpy's dispatched loops out
(``NPY_DISABLE_CPU_FEATURES``). Each setting must find the committed files current within
:data:`auvcosim.fmus.tolerance.REFERENCE_RTOL` of each column's scale (what ``python -m
auvcosim.fmus.references --check`` and ``references6 --check`` do), and the settings must agree with
each other within it; whether they were bit-identical is reported (``-rA`` shows it).

The blocks whose step paths use no BLAS or LAPACK (the plants with RK4, the sensors, the guidance, the
controllers, the planar nonlinear observer: Python-float arithmetic of models/floatmath.py and
elementwise numpy) must give the same bytes under every OpenBLAS kernel; :data:`KERNEL_DEPENDENT` lists
the files that may not, and why.
"""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

from auvcosim.fmus.references import Table
from auvcosim.fmus.tolerance import REFERENCE_RTOL, deviation

# The program each setting runs: every reference file of both registries generated fresh, compared with
# the committed ones by the --check rule; sent back as JSON (the fresh texts and the problems).
_PROGRAM = """
import json, sys
from auvcosim.fmus import references as r3, references6 as r6
files = {**r3.expected_files(), **r6.expected_files()}
checks = r3.compare_files(files)
json.dump({"problems": [f"{c.path.name}: {c.problem}" for c in checks if c.problem],
           "identical": sum(c.bit_identical for c in checks),
           "files": {p.name: t for p, t in files.items()}}, sys.stdout)
"""


#: Files whose computation goes through OpenBLAS/LAPACK: they may differ in the last bits between kernels.
KERNEL_DEPENDENT = {
    "AuvPlant_dop853_ref.csv": "scipy's DOP853 (solve_ivp's stages are BLAS products)",
    "AuvObserver_kalman_ref.csv": "the Kalman filter: expm, solve and 6x6 products every step",
    "AuvObserver_acc_filter_ref.csv": "observer (25): scipy expm of its 12x12 system, 9x9 products",
    "AuvObserver6_ref.csv": "the 3-D observer: scipy expm of the 9x9 forcing for each new rate, products",
    "AuvObserver6_kalman_ref.csv": "the Kalman filter (as above)",
}


def _numpy_dispatch_groups() -> list[str]:
    """numpy's dispatched SIMD groups that this CPU runs (X86_V3, X86_V4, ... beyond the baseline)."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    return [g for g in __cpu_dispatch__ if __cpu_features__.get(g)]


def _settings() -> dict[str, dict[str, str]]:
    """name -> environment overrides. Haswell (AVX2, FMA) and Sandybridge (AVX, no FMA) are kernels any
    AVX2 x86-64 CPU runs; numpy without its dispatched loops where it has some on this CPU."""
    settings = {"OpenBLAS Haswell": {"OPENBLAS_CORETYPE": "Haswell"},
                "OpenBLAS Sandybridge": {"OPENBLAS_CORETYPE": "Sandybridge"}}
    groups = _numpy_dispatch_groups()
    if groups:
        settings["numpy without " + "/".join(groups)] = {"NPY_DISABLE_CPU_FEATURES": " ".join(groups)}
    return settings


X86_64 = platform.machine().lower() in ("x86_64", "amd64")

#: name -> the Popen of each setting's program, started once per process by :func:`start_settings`
_STARTED: dict = {}


def start_settings() -> dict:
    """Start each setting's program in its own process (once; later calls return the same processes).
    tests/fmus/conftest.py calls it when the first FMU test starts, so the three processes run beside the
    tests before this one; the test reads their results."""
    if not _STARTED:
        for name, overrides in _settings().items():
            env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
            env.update(overrides, OPENBLAS_NUM_THREADS="1")   # one BLAS thread, as the project's hosts run
            _STARTED[name] = subprocess.Popen([sys.executable, "-c", _PROGRAM], env=env, stdout=subprocess.PIPE,
                                              stderr=subprocess.PIPE, text=True)
    return _STARTED


def stop_settings() -> None:
    """Kill the processes of :func:`start_settings` that still run (a session that ended before the test)."""
    for proc in _STARTED.values():
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


@pytest.mark.skipif(not X86_64, reason="OpenBLAS x86-64 kernels")
def test_references_hold_under_other_blas_kernels_and_simd_dispatch(record_property):
    settings = _settings()
    procs = start_settings()
    assert procs.keys() == settings.keys()
    runs = {}
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, f"{name}: {err[-2000:]}"
        runs[name] = json.loads(out)

    report, problems = [], []
    for name, run in runs.items():
        n = len(run["files"])
        report.append(f"{name}: {run['identical']} of {n} committed files bit-identical")
        problems += [f"{name}: {p}" for p in run["problems"]]
    first, base = next(iter(runs.items()))
    for name, run in list(runs.items())[1:]:
        assert run["files"].keys() == base["files"].keys()
        differ = []
        for file, text in run["files"].items():
            if text == base["files"][file]:
                continue
            if not file.endswith(".csv"):
                problems.append(f"{name}: {file} differs from {first}'s")
                continue
            mine, theirs = Table.from_csv(text), Table.from_csv(base["files"][file])
            dev = deviation(mine.values, theirs.values)
            differ.append((dev.worst, file))
            if mine.names != theirs.names or not dev.within(REFERENCE_RTOL):
                problems.append(f"{name}: {file} vs {first}: {dev.describe(mine.names, mine.values[:, 0])}")
            if settings[name].keys() == {"OPENBLAS_CORETYPE"} and file not in KERNEL_DEPENDENT:
                problems.append(f"{name}: {file} is not bit-identical to {first}'s ({dev.describe(mine.names)}), "
                                "but its block uses no BLAS")
        worst = max(differ, default=(0.0, ""))
        report.append(f"{name} vs {first}: " + ("bit-identical" if not differ else
                      f"{len(differ)} files differ, worst {worst[0]:.3g} of the column scale ({worst[1]})"))
    for line in report:
        print(line)
    record_property("cross_kernel", "; ".join(report))
    assert problems == [], "\n".join(problems + report)
