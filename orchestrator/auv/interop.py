"""The AUV system in other tools: the closed loop as one FMU, and one scenario in every importer.

* :func:`export_fmu` -- ``auv-cosim export-fmu``: the scenario's system (either DOF set), exported as an
  SSP archive, read back and built into one FMU Container (:mod:`.container`) exposing the recorded
  signals (:func:`container_outputs`: true state, measurements, desired states, tau, theta^, observer
  estimates, way-point index) and the parameters worth tuning (:func:`tunable`), with the scenario's
  values as start values.
* :func:`interop` -- ``auv-cosim interop``: one scenario in our Gauss-Seidel and Jacobi masters,
  libcosim, ecos and fmpy.ssp on the exported SSP, and the one-FMU form in fmpy, libcosim, ecos and
  the plain C host; each compared with the reference run of matching semantics (one row each of
  ``interop.csv``).

Every foreign importer runs in a child process of its own (:func:`.pool.run_isolated`): its engine is
native code this process cannot stop at a step boundary, so a Ctrl-C never lands inside it (the child is
killed, the row says "not run"), a crash in it costs only its row, and with ``step_timeout`` a hung FMU
costs only its row too (status "timeout"). Our own masters run here, under the watchdog when
``step_timeout`` is given (:func:`.watchdog.run_maybe_watched`).
"""
from __future__ import annotations

import contextlib
import csv
import os
import shutil
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from auvcosim.orchestrator.cosim import hosts
from auvcosim.orchestrator.cosim.container import ContainerBuild, ContainerSpec, build_container
from auvcosim.orchestrator.cosim.foreign import fmpy_ssp_semantics, run_fmpy_ssp, run_libcosim
from auvcosim.orchestrator.cosim.interrupt import STOP
from auvcosim.orchestrator.cosim.master import Algorithm, RunStatus, read_interface
from auvcosim.orchestrator.cosim.output import private_folder
from auvcosim.orchestrator.cosim.pool import run_isolated
from auvcosim.orchestrator.cosim.ssp import export_ssp, load_ssp
from auvcosim.orchestrator.cosim.watchdog import run_maybe_watched

from .auv_system import component_parameters, ensure_fmus
from .closed_loop import run_closed_loop
from .layout import layout_of
from .mission import MissionConfig
from .runner import scenario_experiment, scenario_system
from .scenario import Scenario


def container_outputs(mission=MissionConfig()) -> dict:
    """container output name (the FMU variable's own name) -> (instance, variable): the mission signals
    of ``mission``'s DOF set."""
    lay = layout_of(mission)
    smap = lay.signal_map(mission.n_theta)
    return {smap[n][1]: smap[n] for n in lay.signal_names(mission.n_theta)[1:]}


def _elements(name: str, n: int) -> tuple[str, ...]:
    return tuple(f"{name}[{i}]" for i in range(1, n + 1))


def tunable(mission=MissionConfig()) -> dict:
    """instance -> parameters exposed by the one-FMU form (name there: "instance.parameter")."""
    lay = layout_of(mission)
    plant = ("parameter_set", "plant") if lay.dof == 6 else ("parameter_set",)
    return {lay.instance("plant"): plant, lay.instance("sensors"): ("noise_enabled", "seed"),
            lay.instance("guidance"): ("u_c", "rho0"),
            lay.instance("controller"): ("law", "adaptive", *_elements("Lambda", len(lay.tau)),
                                         *_elements("K_D", len(lay.tau)), *_elements("Gamma", mission.n_theta),
                                         "modification", "mod_gain")}


#: The 3-DOF system's container outputs and tunable parameters.
CONTAINER_OUTPUTS = container_outputs()
TUNABLE = tunable()


def container_spec(sc: Scenario, fmi_version: int = 2, algorithm: Algorithm | None = None,
                   components=None) -> ContainerSpec:
    """The :class:`ContainerSpec` of the one-FMU form of ``sc``. A swapped component (``components``:
    names present in the system) exposes only the outputs and parameters its FMU has."""
    alg = Algorithm.parse(algorithm) if algorithm is not None else sc.algorithm
    outputs = container_outputs(sc.mission)
    params = {f"{inst}.{p}": (inst, p) for inst, names in tunable(sc.mission).items() for p in names}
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
        system = scenario_system(sc, fmus)
        ssp = export_ssp(system, scenario_experiment(sc, system), Path(tmp) / "system.ssp", name=sc.name)
        system, _ = load_ssp(ssp, Path(tmp) / "ssp")
        have = {c.name: set(read_interface(c.fmu)[1]) for c in system.components}
        return build_container(system, container_spec(sc, fmi_version, algorithm, have), out)


def build_scenario_fmus(sc: Scenario, out_dir, force: bool = False) -> dict:
    """Build the FMUs of ``sc`` with the scenario's parameters as their start values (in
    modelDescription.xml and in the slaves' own defaults) into ``out_dir``, missing or stale ones
    only; returns {name: path}. A component the scenario swaps for its own FMU is not built."""
    # lazy, like ensure_fmus: pythonfmu's builder stays out of processes that only run FMUs
    from auvcosim.fmus.build import FMUS_ROOT, build_fmu, is_stale

    params = component_parameters(sc.mission)
    out_dir = Path(out_dir)
    paths = {}
    for name in layout_of(sc.mission).fmus:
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
    status: str = "ok"                     # ok | skipped | failed | timeout | not run
    note: str = ""

    FIELDS = ("importer", "version", "semantics", "steps", "max_rel_diff", "reference", "wall_s", "status", "note")

    def cells(self) -> list[str]:
        fmt = {"max_rel_diff": lambda v: f"{v:.3g}", "wall_s": lambda v: f"{v:.2f}"}
        return ["" if getattr(self, f) is None else fmt.get(f, str)(getattr(self, f)) for f in self.FIELDS]


GS, JAC = "Gauss-Seidel", "Jacobi"
FMPY_SSP = "Jacobi; inputs start at 0 (no propagation at initialisation); row k labelled t_k-1"


def max_rel_diff(ref: dict, theirs: dict, keys) -> float:
    """Max over the (reference key, host key) pairs ``keys`` and all rows of |a - b| / max(|a|, 1);
    inf when the rows do not line up or only one side is NaN. Keys the host lacks are left out."""
    worst = 0.0
    for key_ref, key_theirs in keys:
        if key_theirs not in theirs:
            continue
        a, b = np.asarray(ref[key_ref], dtype=float), np.asarray(theirs[key_theirs], dtype=float)
        if a.shape != b.shape or np.any(np.isnan(a) != np.isnan(b)):
            return float("inf")
        with np.errstate(invalid="ignore"):
            d = np.abs(a - b) / np.maximum(np.abs(a), 1.0)
        worst = max(worst, float(np.nanmax(d)) if d.size else 0.0)
    return worst


@contextlib.contextmanager
def private_tmpdir(prefix: str = "auvcosim-interop-"):
    """``$TMPDIR`` of the native importers (ecos leaves ``ecos_ssp_<uuid>/`` folders there, and the
    C host's children inherit it) pointed at a private folder for the block, removed at its end. Python's
    own ``tempfile`` keeps its folder (it read ``$TMPDIR`` once): the FMU extraction cache is unchanged.
    The folder is ``<prefix><pid>-<random>``: the private folders of runs killed by SIGKILL are removed
    here, by the next run (:func:`.output.private_folder`)."""
    folder = private_folder(tempfile.gettempdir(), prefix)   # (fixed before $TMPDIR changes)
    old = os.environ.get("TMPDIR")
    os.environ["TMPDIR"] = str(folder)
    try:
        yield Path(folder)
    finally:
        if old is None:
            os.environ.pop("TMPDIR", None)
        else:
            os.environ["TMPDIR"] = old
        shutil.rmtree(folder, ignore_errors=True)


def interop(sc: Scenario, out_dir, duration: float | None = None, fmu_dir=None, progress=print,
            step_timeout: float | None = None) -> list[InteropRow]:
    """Run ``sc`` in every importer installed; write ``out_dir/interop.csv``; return the rows.
    ``step_timeout`` (s): a hung FMU costs only its row (see the module docstring).

    References: our Gauss-Seidel master is compared with the in-process loop (its bit-for-bit twin),
    every Jacobi host with our Jacobi master, the one-FMU forms with our master of their algorithm,
    fmpy.ssp with our Jacobi master in its semantics (see :data:`FMPY_SSP`). Divergence bounds of
    the scenario are not applied (the other hosts have none)."""
    if duration is not None:
        sc = replace(sc, mission=replace(sc.mission, duration=float(duration)))
    with private_tmpdir() as tmp:
        matrix = _Matrix(replace(sc, bounds={}, record=None), Path(out_dir), fmu_dir, progress, step_timeout, tmp)
        if matrix.our_masters():
            matrix.ssp_hosts()
            matrix.one_fmu_hosts()
        elif STOP.signal is not None:
            matrix.rows.append(InteropRow("(the SSP and one-FMU importers)", "", "", "", status=NOT_RUN,
                                          note=f"interrupted by {STOP.signal}"))
    _write(matrix.out, matrix.rows)
    return matrix.rows


#: the status of an importer not run because a signal stopped the matrix
NOT_RUN = "not run"


class _Matrix:
    """The runs of :func:`interop`: one method per group of importers, one :meth:`row` per importer."""

    def __init__(self, sc: Scenario, out: Path, fmu_dir, progress, step_timeout=None, tmp=None):
        self.sc, self.out, self.fmu_dir, self.progress = sc, out, fmu_dir, progress
        self.step_timeout, self.tmp = step_timeout, Path(tmp) if tmp is not None else None
        out.mkdir(parents=True, exist_ok=True)
        self.fmus = ensure_fmus(fmu_dir)
        self.system = scenario_system(sc, self.fmus)
        self.h, self.stop = sc.mission.step, sc.mission.duration
        self.names = layout_of(sc.mission).signal_names(sc.mission.n_theta)[1:]
        self.signals = list(layout_of(sc.mission).record(sc.mission.n_theta))
        self.outputs = container_outputs(sc.mission)
        # the mission signals the system's FMUs have: a swapped-in FMU (a controller of your own) may lack
        # some (theta_hat[i]); those are neither recorded nor compared
        declared = {c.name: read_interface(c.fmu)[1] for c in self.system.components}
        kept = [(n, (i, v)) for n, (i, v) in zip(self.names, self.signals) if v in declared.get(i, {})]
        if len(kept) < len(self.signals):
            self.names, self.signals = [n for n, _ in kept], [s for _, s in kept]
            self.outputs = {k: (i, v) for k, (i, v) in self.outputs.items() if v in declared.get(i, {})}
            self.sc = sc = replace(sc, record=tuple(self.signals))
        self.full = [(f"{i}.{v}",) * 2 for i, v in self.signals]        # (reference key, host key)
        self.types = {f"{i}.{v}": declared[i][v].type for i, v in self.signals}
        self.rows: list[InteropRow] = []
        self.refs: dict = {}                                            # Algorithm -> our run's signals
        self.c_host = None

    def isolated(self, run):
        """``run()`` in a child process (:func:`.pool.run_isolated`, its own folder in the private
        ``$TMPDIR``, removed after it); its value, or its exception. A timeout is :class:`_Timeout`."""
        folder = Path(tempfile.mkdtemp(prefix="row-", dir=self.tmp)) if self.tmp is not None else None
        try:
            done = run_isolated(run, step_timeout=self.step_timeout, steps=_steps(self.stop, self.h), tmpdir=folder)
        finally:
            if folder is not None:
                shutil.rmtree(folder, ignore_errors=True)
        if done.status == "timeout":
            raise _Timeout(done.note)
        return done.result()

    def row(self, row: InteropRow, run, reference, keys, isolated: bool = True) -> None:
        """Run ``run()`` (another tool's engine: in a child process, :meth:`isolated`), compare its
        signals ``keys`` with ``reference`` (a dict, a function giving one -- also run isolated --, or
        None: not compared), append the row. After a signal (the stop flag) nothing more runs: the row
        says ``not run``, and a run the signal stopped is not a result."""
        t0 = time.perf_counter()
        if STOP.signal is not None:
            row.status, row.note = NOT_RUN, f"interrupted by {STOP.signal}"
            self.rows.append(row)
            return
        try:
            res = self.isolated(run) if isolated else run()
            row.wall_s = time.perf_counter() - t0
            # rows t_0 .. t_n; fmpy.ssp has no row at t_0
            row.steps = len(res["time"]) - (row.semantics != FMPY_SSP)
            reference = self.isolated(reference) if callable(reference) else reference
            if reference is not None:
                row.max_rel_diff = max_rel_diff(reference, res, keys)
        except hosts.HostMissing as exc:
            row.status, row.note = "skipped", f"install: {exc.install}"
        except _Timeout as exc:
            row.status, row.note, row.wall_s = "timeout", str(exc)[:300], time.perf_counter() - t0
        except Exception as exc:  # noqa: BLE001 -- a failing importer is a row of the matrix, not a crash
            row.status, row.note = "failed", f"{type(exc).__name__}: {exc}"[:300]
        if STOP.signal is not None:
            row.status, row.note, row.max_rel_diff = NOT_RUN, f"interrupted by {STOP.signal} while it ran", None
        self.rows.append(row)
        if self.progress:
            diff = f", max rel. diff {row.max_rel_diff:.3g}" if row.max_rel_diff is not None else ""
            self.progress(f"  {row.importer}: {row.status}{diff}")

    def _ours(self, algorithm: Algorithm) -> dict:
        res = run_maybe_watched(self.system, replace(scenario_experiment(self.sc, self.system), algorithm=algorithm),
                                self.step_timeout)
        if res.status == "timeout":          # the watchdog stopped a hung FMU (it names it)
            raise _Timeout(f"our {algorithm.value} run: {res.error}")
        if res.status != RunStatus.OK:
            raise RuntimeError(f"our {algorithm.value} run: {res.status}: {res.error}")
        self.refs[algorithm] = res.as_dict()
        return self.refs[algorithm]

    def our_masters(self) -> bool:
        """Our two masters, the references of everything else; True if both ran."""
        version = _version()
        if self.sc.components:   # a swapped component: no in-process twin to compare with
            inproc, ref = None, "(reference)"
        else:
            mission = run_closed_loop(self.sc.mission)
            inproc = {f"{i}.{v}": mission[n] for n, (i, v) in zip(self.names, self.signals)}
            ref = "in-process loop"
        self.row(InteropRow("auv-cosim gauss-seidel", version, GS, ref),
                 lambda: self._ours(Algorithm.GAUSS_SEIDEL), inproc, self.full, isolated=False)
        self.row(InteropRow("auv-cosim jacobi", version, JAC, "(reference)"),
                 lambda: self._ours(Algorithm.JACOBI), None, (), isolated=False)
        return len(self.refs) == 2

    def ssp_hosts(self) -> None:
        """The exported SSP in libcosim, ecos and fmpy.ssp."""
        sc, jac = self.sc, self.refs[Algorithm.JACOBI]
        ssp = export_ssp(self.system, scenario_experiment(sc, self.system), self.out / "system.ssp", name=sc.name)
        real_int = [(i, v) for i, v in self.signals if self.types[f"{i}.{v}"] != "Boolean"]

        def libcosim():
            hosts.require("libcosimpy")
            return run_libcosim(ssp, self.stop, self.h, real_int)

        self.row(InteropRow("libcosim (SSP)", hosts.host_version("libcosimpy") or "", JAC, "auv-cosim jacobi"),
                 libcosim, jac, self.full)
        self.row(InteropRow("ecos (SSP)", hosts.host_version("ecospy") or "", JAC, "auv-cosim jacobi",
                            note=f"init(parameter_set={sc.name!r})"),
                 lambda: hosts.run_ecos_ssp(ssp, self.signals, self.types, self.stop, self.h, sc.name), jac, self.full)
        exp = replace(scenario_experiment(sc, self.system), algorithm=Algorithm.JACOBI)
        self.row(InteropRow("fmpy.ssp (SSP)", hosts.host_version("fmpy") or "?", FMPY_SSP,
                            "auv-cosim jacobi, fmpy.ssp semantics",
                            note="parameters passed as parameter_set (it ignores the SSD's bindings)"),
                 lambda: _as_dict(run_fmpy_ssp(ssp, self.stop, self.h)), lambda: fmpy_ssp_semantics(self.system, exp),
                 self.full)

    def one_fmu_hosts(self) -> None:
        """The closed loop as one FMU (both algorithms; FMI 3 for the scenario's) in every host."""
        toolbox = hosts.host_version("fmu_manipulation_toolbox")
        if toolbox is None:
            for host in ("fmpy", "libcosim", "ecos", "C host"):
                self.rows.append(InteropRow(f"one FMU in {host}", "", "", "", status="skipped",
                                            note=f"install: {hosts.INSTALL['fmu_manipulation_toolbox']}"))
            return
        sc, stop, h = self.sc, self.stop, self.h
        keys = [(f"{i}.{v}", k) for k, (i, v) in self.outputs.items()]
        types = {k: self.types[f"{i}.{v}"] for k, (i, v) in self.outputs.items()}
        fmpy_version = f"{hosts.host_version('fmpy')}; fmu-manipulation-toolbox {toolbox}"
        for alg in (Algorithm.GAUSS_SEIDEL, Algorithm.JACOBI):
            fmu = self.out / f"closed_loop_{alg.value}.fmu"
            if STOP.signal is None:
                export_fmu(replace(sc, algorithm=alg), fmu, fmu_dir=self.fmu_dir)
            label, ref, rname = _container_semantics(alg), self.refs[alg], f"auv-cosim {alg.value}"
            names = list(self.outputs)
            self.row(InteropRow(f"one FMU ({alg.value}) in fmpy", fmpy_version, label, rname),
                     lambda: hosts.run_fmu_fmpy(fmu, stop, h), ref, keys)
            self.row(InteropRow(f"one FMU ({alg.value}) in libcosim", hosts.host_version("libcosimpy") or "", label,
                                rname), lambda: hosts.run_fmu_libcosim(fmu, names, types, stop, h), ref, keys)
            self.row(InteropRow(f"one FMU ({alg.value}) in ecos", hosts.host_version("ecospy") or "", label, rname),
                     lambda: hosts.run_fmu_ecos(fmu, names, types, stop, h), ref, keys)
            self.row(InteropRow(f"one FMU ({alg.value}) in C host", "gcc, LD_PRELOAD=libpython", label, rname,
                                note="Real outputs"), lambda: hosts.run_fmu_c(fmu, names, stop, h, exe=self._c_host()),
                     ref, keys)
        # an FMI 3.0 container of the same five FMI 2.0 FMUs (the toolbox cannot expose their Booleans there)
        alg = sc.algorithm
        fmu3 = self.out / f"closed_loop_{alg.value}_fmi3.fmu"
        warnings = export_fmu(sc, fmu3, fmi_version=3, fmu_dir=self.fmu_dir).warnings if STOP.signal is None else ()
        dropped = sorted(k for k in self.outputs if any(f"'{k}'" in w for w in warnings))
        note = "FMI 3.0 container" + (f"; not exposed (Boolean): {', '.join(dropped)}" if dropped else "")
        names3 = [k for k in self.outputs if k not in dropped]
        label, ref, rname = _container_semantics(alg), self.refs[alg], f"auv-cosim {alg.value}"
        self.row(InteropRow(f"one FMU FMI 3 ({alg.value}) in fmpy", fmpy_version, label, rname, note=note),
                 lambda: hosts.run_fmu_fmpy(fmu3, stop, h), ref, keys)
        self.row(InteropRow(f"one FMU FMI 3 ({alg.value}) in ecos", hosts.host_version("ecospy") or "", label, rname,
                            note=note), lambda: hosts.run_fmu_ecos(fmu3, names3, types, stop, h), ref, keys)
        self.rows.append(InteropRow(f"one FMU FMI 3 ({alg.value}) in libcosim", hosts.host_version("libcosimpy") or "",
                                    label, "", status="skipped",
                                    note="not run: libcosim loads FMI 2.0 FMUs (an FMI 3.0 one crashed the process "
                                         "here)"))

    def _c_host(self):
        if self.c_host is None:
            self.c_host = hosts.compile_c_host(self.out)
        return self.c_host


class _Timeout(Exception):
    """A row's run made no progress within the step timeout (a hung FMU): the row's status is "timeout"."""


def _steps(stop: float, h: float) -> int:
    return max(1, int(round(stop / h)))


def _container_semantics(alg: Algorithm) -> str:
    return GS + " (sequential)" if alg is Algorithm.GAUSS_SEIDEL else JAC + " (parallel)"


def _as_dict(structured) -> dict:
    return {name: structured[name] for name in structured.dtype.names}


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
