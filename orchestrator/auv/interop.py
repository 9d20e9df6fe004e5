"""The AUV system in other tools: the closed loop as one FMU, and one scenario in every importer.

* :func:`export_fmu` -- ``auv-cosim export-fmu``: the scenario's system, exported as an SSP archive,
  read back and built into one FMU Container (:mod:`.container`) exposing the recorded signals
  (:data:`CONTAINER_OUTPUTS`: true state, measurements, desired states, tau, theta^, observer
  estimates, way-point index) and the parameters worth tuning (:data:`TUNABLE`), with the
  scenario's values as start values.
* :func:`interop` -- ``auv-cosim interop``: one scenario in our Gauss-Seidel and Jacobi masters,
  libcosim, ecos and fmpy.ssp on the exported SSP, and the one-FMU form in fmpy, libcosim, ecos and
  the plain C host; each compared with the reference run of matching semantics (one row each of
  ``interop.csv``).
"""
from __future__ import annotations

import csv
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from auvcosim.fmus.build import FMUS_ROOT, build_fmu, is_stale
from auvcosim.orchestrator.cosim.container import ContainerBuild, ContainerSpec, build_container
from auvcosim.orchestrator.cosim.master import Algorithm, read_interface
from auvcosim.orchestrator.cosim.ssp import export_ssp, load_ssp

from .auv_system import FMU_NAMES, SIGNAL_MAP, component_parameters, ensure_fmus
from .closed_loop import SIGNALS
from .runner import scenario_experiment, scenario_system
from .scenario import Scenario

#: container output name (the FMU variable's own name) -> (instance, variable): the mission signals
CONTAINER_OUTPUTS = {SIGNAL_MAP[n][1]: SIGNAL_MAP[n] for n in SIGNALS[1:]}


def _vec(name: str, n: int) -> tuple[str, ...]:
    return tuple(f"{name}[{i}]" for i in range(1, n + 1))


#: instance -> parameters exposed by the one-FMU form (name there: "instance.parameter")
TUNABLE = {
    "plant": ("parameter_set",),
    "sensors": ("noise_enabled", "seed"),
    "guidance": ("u_c", "rho0"),
    "controller": ("law", "adaptive", *_vec("Lambda", 3), *_vec("K_D", 3), *_vec("Gamma", 8), "modification",
                   "mod_gain"),
}


def container_spec(sc: Scenario, fmi_version: int = 2, algorithm: Algorithm | None = None,
                   components=None) -> ContainerSpec:
    """The :class:`ContainerSpec` of the one-FMU form of ``sc``. A swapped component (``components``:
    names present in the system) exposes only the outputs and parameters its FMU has."""
    alg = Algorithm.parse(algorithm) if algorithm is not None else sc.algorithm
    outputs = dict(CONTAINER_OUTPUTS)
    params = {f"{inst}.{p}": (inst, p) for inst, names in TUNABLE.items() for p in names}
    if components is not None:
        outputs = {k: v for k, v in outputs.items() if v[1] in components.get(v[0], ())}
        params = {k: v for k, v in params.items() if v[1] in components.get(v[0], ())}
    return ContainerSpec(outputs=outputs, parameters=params, step_size=sc.mission.step, algorithm=alg,
                         fmi_version=fmi_version, stop_time=sc.mission.duration)


def export_fmu(sc: Scenario, out, fmi_version: int = 2, algorithm: Algorithm | None = None,
               fmu_dir=None) -> ContainerBuild:
    """Build the closed loop of ``sc`` as one FMU at ``out``: exported as an SSP, read back, packed by
    the FMU Container (see the module docstring)."""
    fmus = ensure_fmus(fmu_dir)
    with tempfile.TemporaryDirectory(prefix="auvcosim_export_fmu_") as tmp:
        ssp = export_ssp(scenario_system(sc, fmus), scenario_experiment(sc), Path(tmp) / "system.ssp", name=sc.name)
        system, _ = load_ssp(ssp, Path(tmp) / "ssp")
        have = {c.name: set(read_interface(c.fmu)[1]) for c in system.components}
        return build_container(system, container_spec(sc, fmi_version, algorithm, have), out)


def build_scenario_fmus(sc: Scenario, out_dir, force: bool = False) -> dict:
    """Build the FMUs of ``sc`` with the scenario's parameters as their start values (in
    modelDescription.xml and in the slaves' own defaults) into ``out_dir``, missing or stale ones
    only; returns {name: path}. A component the scenario swaps for its own FMU is not built."""
    params = component_parameters(sc.mission)
    out_dir = Path(out_dir)
    paths = {}
    for name in FMU_NAMES:
        if name in sc.components:
            continue
        folder, target = FMUS_ROOT / name, out_dir / f"{name}.fmu"
        if force or is_stale(folder, target, starts=params[name]):
            build_fmu(folder, out_dir, starts=params[name], scenario=sc.name)
        paths[name] = target
    return paths


# -- the interop matrix -------------------------------------------------------------------------------

@dataclass
class InteropRow:
    """One importer's run of the scenario, compared with the reference run of matching semantics."""

    importer: str
    version: str
    semantics: str
    reference: str
    steps: int | None = None
    max_rel_diff: float | None = None      # max over signals and steps of |a - b| / max(|a|, 1)
    wall_s: float | None = None
    status: str = "ok"                     # ok | skipped | failed
    note: str = ""

    FIELDS = ("importer", "version", "semantics", "steps", "max_rel_diff", "reference", "wall_s", "status", "note")

    def cells(self) -> list[str]:
        fmt = {"max_rel_diff": lambda v: f"{v:.3g}", "wall_s": lambda v: f"{v:.2f}"}
        return ["" if getattr(self, f) is None else fmt.get(f, str)(getattr(self, f)) for f in self.FIELDS]


GS, JAC = "Gauss-Seidel", "Jacobi"
FMPY_SSP = "Jacobi; inputs start at 0 (no propagation at initialisation); row k labelled t_k-1"


def max_rel_diff(ref: dict, theirs: dict, keys) -> tuple[float, int]:
    """(max over ``keys`` and rows of |a - b| / max(|a|, 1), number of signals compared); rows must agree."""
    worst, n = 0.0, 0
    for key_ref, key_theirs in keys:
        if key_theirs not in theirs:
            continue
        a, b = np.asarray(ref[key_ref], dtype=float), np.asarray(theirs[key_theirs], dtype=float)
        if a.shape != b.shape:
            return float("inf"), n + 1
        with np.errstate(invalid="ignore"):
            d = np.abs(a - b) / np.maximum(np.abs(a), 1.0)
        worst = max(worst, float(np.nanmax(d)) if d.size else 0.0)
        if np.any(np.isnan(a) != np.isnan(b)):
            worst = float("inf")
        n += 1
    return worst, n


def interop(sc: Scenario, out_dir, duration: float | None = None, fmu_dir=None, progress=print) -> list[InteropRow]:
    """Run ``sc`` in every importer installed; write ``out_dir/interop.csv``; return the rows.

    References: our Gauss-Seidel master is compared with the in-process loop (its bit-for-bit twin),
    every Jacobi host with our Jacobi master, the one-FMU forms with our master of their algorithm,
    fmpy.ssp with our Jacobi master in its semantics (see :data:`FMPY_SSP`). Divergence bounds of
    the scenario are not applied (the other hosts have none)."""
    from auvcosim.orchestrator.cosim import hosts
    from auvcosim.orchestrator.cosim.foreign import fmpy_ssp_semantics, run_fmpy_ssp, run_libcosim
    from auvcosim.orchestrator.cosim.master import CoSimulation

    from .closed_loop import run_closed_loop

    if duration is not None:
        sc = replace(sc, mission=replace(sc.mission, duration=float(duration)))
    sc = replace(sc, bounds={}, record=None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmus = ensure_fmus(fmu_dir)
    system, h, stop = scenario_system(sc, fmus), sc.mission.step, sc.mission.duration
    rows: list[InteropRow] = []
    refs: dict = {}

    def timed(row: InteropRow, run, compare):
        """Run ``run()``; compare its result with ``compare(result) -> (diff, steps)``; append the row."""
        t0 = time.perf_counter()
        try:
            res = run()
            row.wall_s = time.perf_counter() - t0
            row.max_rel_diff, row.steps = compare(res)
        except hosts.HostMissing as exc:
            row.status, row.note = "skipped", f"install: {exc.install}"
        except Exception as exc:  # noqa: BLE001 -- a failing importer is a row of the matrix, not a crash
            row.status, row.note = "failed", f"{type(exc).__name__}: {exc}"[:300]
        rows.append(row)
        if progress:
            progress(f"  {row.importer}: {row.status}" + (f", max rel. diff {row.max_rel_diff:.3g}"
                                                           if row.max_rel_diff is not None else ""))

    signals = [SIGNAL_MAP[n] for n in SIGNALS[1:]]
    full = [(f"{i}.{v}",) * 2 for i, v in signals]
    ours_version = _version()
    fmpy_version = hosts.host_version("fmpy") or "?"

    # our two masters (the references)
    mission = run_closed_loop(sc.mission) if not sc.components else None
    for alg, label in ((Algorithm.GAUSS_SEIDEL, GS), (Algorithm.JACOBI, JAC)):
        exp = replace(scenario_experiment(sc), algorithm=alg)

        def run(exp=exp):
            res = CoSimulation(system).run(exp)
            if res.status != "ok":
                raise RuntimeError(f"our {exp.algorithm.value} run: {res.status}: {res.error}")
            refs[exp.algorithm] = res.as_dict()
            return res

        def compare(res, alg=alg):
            if alg is Algorithm.GAUSS_SEIDEL and mission is not None:
                sig = {f"{i}.{v}": mission[n] for n, (i, v) in zip(SIGNALS[1:], signals)}
                return max_rel_diff(sig, refs[alg], full)[0], len(res.time) - 1
            return None, len(res.time) - 1

        ref = "in-process loop" if alg is Algorithm.GAUSS_SEIDEL and mission is not None else "(reference)"
        timed(InteropRow(f"auv-cosim {alg.value}", ours_version, label, ref), run, compare)
    if Algorithm.JACOBI not in refs or Algorithm.GAUSS_SEIDEL not in refs:
        _write(out, rows)
        return rows
    types = {f"{i}.{v}": read_interface(fmus[i])[1][v].type for i, v in signals}
    jac, gs = refs[Algorithm.JACOBI], refs[Algorithm.GAUSS_SEIDEL]
    n = int(round(stop / h))

    # the exported SSP in other masters
    ssp = export_ssp(system, scenario_experiment(sc), out / "system.ssp", name=sc.name)
    real_int = [(i, v) for i, v in signals if types[f"{i}.{v}"] != "Boolean"]
    timed(InteropRow("libcosim (SSP)", hosts.host_version("libcosimpy") or "", JAC, "auv-cosim jacobi"),
          lambda: (hosts._need("libcosimpy"), run_libcosim(ssp, stop, h, real_int))[1],
          lambda r: (max_rel_diff(jac, r, full)[0], len(r["time"]) - 1))
    timed(InteropRow("ecos (SSP)", hosts.host_version("ecospy") or "", JAC, "auv-cosim jacobi",
                     note=f"init(parameter_set={sc.name!r})"),
          lambda: hosts.run_ecos_ssp(ssp, signals, types, stop, h, sc.name),
          lambda r: (max_rel_diff(jac, r, full)[0], len(r["time"]) - 1))

    def fmpy_ssp_compare(r):
        ref = refs.get("fmpy-ssp")
        if ref is None:
            exp = replace(scenario_experiment(sc), algorithm=Algorithm.JACOBI)
            ref = refs["fmpy-ssp"] = fmpy_ssp_semantics(system, exp)
        return max_rel_diff(ref, {k: r[k] for k in r.dtype.names}, full)[0], len(r)

    timed(InteropRow("fmpy.ssp (SSP)", fmpy_version, FMPY_SSP, "auv-cosim jacobi, fmpy.ssp semantics",
                     note="parameters passed as parameter_set (it ignores the SSD's bindings)"),
          lambda: run_fmpy_ssp(ssp, stop, h), fmpy_ssp_compare)

    # the closed loop as one FMU
    if hosts.host_version("fmu_manipulation_toolbox") is None:
        for host in ("fmpy", "libcosim", "ecos", "C host"):
            rows.append(InteropRow(f"one FMU in {host}", "", "", "", status="skipped",
                                   note=f"install: {hosts.INSTALL['fmu_manipulation_toolbox']}"))
        _write(out, rows)
        return rows
    names = list(CONTAINER_OUTPUTS)
    ctypes_ = {k: types[f"{i}.{v}"] for k, (i, v) in CONTAINER_OUTPUTS.items()}
    short = [(f"{i}.{v}", k) for k, (i, v) in CONTAINER_OUTPUTS.items()]
    tool = f"fmu-manipulation-toolbox {hosts.host_version('fmu_manipulation_toolbox')}"
    exe = None
    for alg, label, ref in ((Algorithm.GAUSS_SEIDEL, GS + " (sequential)", gs), (Algorithm.JACOBI, JAC + " (parallel)", jac)):
        fmu = out / f"closed_loop_{alg.value}.fmu"
        export_fmu(replace(sc, algorithm=alg), fmu, fmu_dir=fmu_dir)
        cmp = (lambda r, ref=ref: (max_rel_diff(ref, r, short)[0], len(r["time"]) - 1))
        rref = f"auv-cosim {alg.value}"
        timed(InteropRow(f"one FMU ({alg.value}) in fmpy", f"{fmpy_version}; {tool}", label, rref),
              lambda fmu=fmu: hosts.run_fmu_fmpy(fmu, stop, h), cmp)
        timed(InteropRow(f"one FMU ({alg.value}) in libcosim", hosts.host_version("libcosimpy") or "", label, rref),
              lambda fmu=fmu: hosts.run_fmu_libcosim(fmu, names, ctypes_, stop, h), cmp)
        timed(InteropRow(f"one FMU ({alg.value}) in ecos", hosts.host_version("ecospy") or "", label, rref),
              lambda fmu=fmu: hosts.run_fmu_ecos(fmu, names, ctypes_, stop, h), cmp)

        def c_run(fmu=fmu):
            nonlocal exe
            if exe is None:
                exe = hosts.compile_c_host(out)
            return hosts.run_fmu_c(fmu, names, stop, h, exe=exe)

        timed(InteropRow(f"one FMU ({alg.value}) in C host", "gcc, LD_PRELOAD=libpython", label, rref,
                         note="Real outputs"), c_run, cmp)
    # an FMI 3.0 container of the same five FMI 2.0 FMUs (the toolbox cannot expose their Booleans in FMI 3)
    alg = sc.algorithm
    fmu3 = out / f"closed_loop_{alg.value}_fmi3.fmu"
    build3 = export_fmu(sc, fmu3, fmi_version=3, fmu_dir=fmu_dir)
    ref3 = gs if alg is Algorithm.GAUSS_SEIDEL else jac
    dropped = sorted(k for k in CONTAINER_OUTPUTS if any(f"'{k}'" in w for w in build3.warnings))
    note3 = f"FMI 3.0 container; not exposed (Boolean): {', '.join(dropped)}" if dropped else "FMI 3.0 container"
    names3 = [k for k in names if k not in dropped]
    cmp3 = (lambda r: (max_rel_diff(ref3, r, short)[0], len(r["time"]) - 1))
    label3 = (GS + " (sequential)") if alg is Algorithm.GAUSS_SEIDEL else (JAC + " (parallel)")
    timed(InteropRow(f"one FMU FMI 3 ({alg.value}) in fmpy", f"{fmpy_version}; {tool}", label3,
                     f"auv-cosim {alg.value}", note=note3), lambda: hosts.run_fmu_fmpy(fmu3, stop, h), cmp3)
    timed(InteropRow(f"one FMU FMI 3 ({alg.value}) in ecos", hosts.host_version("ecospy") or "", label3,
                     f"auv-cosim {alg.value}", note=note3),
          lambda: hosts.run_fmu_ecos(fmu3, names3, ctypes_, stop, h), cmp3)
    rows.append(InteropRow(f"one FMU FMI 3 ({alg.value}) in libcosim", hosts.host_version("libcosimpy") or "",
                           label3, "", status="skipped",
                           note="not run: libcosim loads FMI 2.0 FMUs (an FMI 3.0 one crashed the process here)"))
    _write(out, rows)
    return rows


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("auv-cosim")
    except metadata.PackageNotFoundError:  # pragma: no cover
        return "?"


def _write(out: Path, rows: list[InteropRow]) -> Path:
    path = out / "interop.csv"
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(InteropRow.FIELDS)
        for r in rows:
            w.writerow(r.cells())
    return path


def format_rows(rows: list[InteropRow]) -> str:
    """The matrix as an aligned text table (what ``auv-cosim interop`` prints)."""
    table = [list(InteropRow.FIELDS)] + [r.cells() for r in rows]
    cols = [f for f in range(len(InteropRow.FIELDS)) if InteropRow.FIELDS[f] != "note"]
    widths = [max(len(row[c]) for row in table) for c in cols]
    lines = []
    for row in table:
        line = "  ".join(row[c].ljust(w) for c, w in zip(cols, widths))
        note = row[InteropRow.FIELDS.index("note")]
        lines.append(line + (f"  {note}" if note else ""))
    return "\n".join(lines)
