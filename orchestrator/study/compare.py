"""Compare controllers on one scenario through the FMUs: ``auv-cosim compare``.

``auv-cosim compare [--scenario FILE] [--noise] [--seeds N] --controller NAME[=FMU] ... [--out DIR]``

runs one scenario (default: the reproduction's, :func:`.reproduce.paper_scenario`) once per controller
-- a built-in case (``asb_adaptive``, ``asb_perfect``, ``dcal_adaptive``, ``dcal_perfect``, ``pd``) or
``label=path/to/controller.fmu`` -- through the master, with N noise seeds when asked (seeds 0 .. N-1), and
writes into DIR

* ``compare.csv``: rows J_uv, J_r, J_psi, J_tau, a column per controller (with N > 1 two: the mean and the
  95 % confidence half-width, Student t, over the runs that finished);
* ``compare_errors.png`` (u~, v~, r~, psi~ against time) and ``compare_tau.png`` (tau) for every controller
  (the first seed's run);
* ``compare.md``: what was run, the table, the figures.

A controller FMU must offer the controller interface (docs/controller-interface.md,
:mod:`auvcosim.orchestrator.auv.controller_interface`); one that does not is refused before anything runs, with every mismatch of
every FMU listed. A foreign controller gets no parameters from the system (it runs on its own defaults)
and the scenario's divergence bounds on the controller instance apply to the built-in cases only. Runs go
on the core's process pool (the sweep's, :func:`auvcosim.orchestrator.cosim.pool.run_pool`): a worker
that dies costs only the run it was doing (status ``worker-died``).
"""
from __future__ import annotations

import contextlib
import csv
import io
import math
import re
import sys
import time
from dataclasses import dataclass, field, replace
from types import SimpleNamespace
from pathlib import Path

import numpy as np

from auvcosim.models.indices import INDEX_NAMES
from auvcosim.models.indices6 import INDEX6_NAMES, INDEX6_UNITS
from auvcosim.models.kinematics import wrap_angle
from auvcosim.orchestrator.auv.auv_system import ensure_fmus
from auvcosim.orchestrator.auv.layout import PLANAR, Layout, layout_of
from auvcosim.orchestrator.auv.mission import ControllerCase
from auvcosim.orchestrator.auv.controller_interface import INTERFACE_DOC, controller_problems
from auvcosim.orchestrator.auv.plots import pyplot
from auvcosim.orchestrator.auv.runner import scenario_system
from auvcosim.orchestrator.auv.scenario import Scenario, load_scenario
from auvcosim.orchestrator.cosim import limits
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.formats import require, write_html, write_table_mat
from auvcosim.orchestrator.cosim.interrupt import exit_status, stop_on_signals
from auvcosim.orchestrator.cosim.master import Experiment, RunStatus
from auvcosim.orchestrator.cosim.output import OutputDir
from auvcosim.orchestrator.cosim.pool import ranges, run_batch, worker_count
from auvcosim.orchestrator.cosim.watchdog import run_maybe_watched

from .reproduce import CASES, MAX_SEEDS, PAPER_TABLE1, PAPER_TABLE2, paper_scenario

#: Built-in controllers by command-line name.
BUILTIN = {case.name.lower(): case for case in ControllerCase}
#: The units of each index, by name (the 3-DOF indices are the first four of the 6-DOF ones).
INDEX_UNITS = dict(zip(INDEX6_NAMES, INDEX6_UNITS))


def recorded(layout: Layout) -> tuple:
    """Signals recorded in every run (in-process names; see :meth:`.layout.Layout.signal_map`), enough for
    the indices and the figures, and offered by any controller that fits the interface."""
    return tuple(dict.fromkeys(("x", "y") + layout.index_signals))
_LABEL = re.compile(r"[A-Za-z0-9_.+-]+")


def _noise_enabled(mission) -> bool:
    """Whether ``mission`` (either DOF set) has the measurement noise on."""
    return (mission.sensors.planar if mission.dof == 6 else mission.sensors).noise_enabled


def _with_seed(mission, seed: int):
    """``mission`` with the noise on and seed ``seed`` (6 DOF: both generators derive from it)."""
    planar = mission.sensors.planar if mission.dof == 6 else mission.sensors
    planar = replace(planar, noise_enabled=True, seed=seed)
    return replace(mission, sensors=replace(mission.sensors, planar=planar) if mission.dof == 6 else planar)


@dataclass(frozen=True)
class ControllerSpec:
    """One controller of a comparison: a built-in ``case`` or a controller ``fmu`` file, and its label."""

    label: str
    case: ControllerCase | None = None
    fmu: str | None = None

    @classmethod
    def parse(cls, text: str) -> "ControllerSpec":
        """``NAME`` (a built-in) or ``LABEL=path/to/controller.fmu``."""
        if "=" in text:
            label, _, path = text.partition("=")
            if not _LABEL.fullmatch(label) or not path:
                raise ConfigurationError(f"--controller {text!r}: expected LABEL=path/to/controller.fmu with a "
                                         "label of letters, digits and _.+-", "compare")
            return cls(label, fmu=path)
        if text not in BUILTIN:
            raise ConfigurationError(f"--controller {text!r} is not a built-in controller ({', '.join(BUILTIN)}) "
                                     "nor LABEL=path/to/controller.fmu", "compare")
        return cls(text, case=BUILTIN[text])


@dataclass(frozen=True)
class CompareConfig:
    """What to compare: the controllers, the scenario (None: the reproduction's), noise and seeds."""

    controllers: tuple
    scenario: object = None           # a scenario.Scenario, or None for reproduce.paper_scenario()
    noise: bool = False               # switch the measurement noise (51)-(54) on
    seeds: int = 1                    # noise seeds 0 .. seeds-1 (needs noise when > 1)
    duration: float | None = None     # override the scenario's duration [s]
    workers: int | None = None        # pool size (default: CPU count, at most the runs)
    step_timeout: float | None = None  # s: each run watched, a hung FMU stops only its run

    def __post_init__(self):
        problems = []
        specs = tuple(ControllerSpec.parse(c) if isinstance(c, str) else c for c in self.controllers)
        object.__setattr__(self, "controllers", specs)
        if not specs:
            problems.append("give at least one --controller")
        labels = [s.label for s in specs]
        twice = sorted({x for x in labels if labels.count(x) > 1})
        if twice:
            problems.append(f"controller labels {twice} are given more than once")
        if isinstance(self.seeds, bool) or not (isinstance(self.seeds, int) and 1 <= self.seeds <= MAX_SEEDS):
            problems.append(f"seeds = {self.seeds!r} must be an integer in [1, {MAX_SEEDS}]")
        elif self.seeds > 1 and not self.noise and not self._scenario_noise():
            problems.append(f"seeds = {self.seeds} without noise: every seed would give the same run (add --noise)")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            problems.append(f"duration = {self.duration!r} s must be a finite number > 0")
        if self.workers is not None and (isinstance(self.workers, bool) or not isinstance(self.workers, int)
                                         or not 1 <= self.workers <= limits.MAX_WORKERS):
            problems.append(f"workers = {self.workers!r} must be an integer in [1, {limits.MAX_WORKERS}]")
        name = self.layout.instance("controller")
        if self.scenario is not None and name in self.scenario.components:
            problems.append(f"the scenario swaps the controller ([components.{name}]); compare chooses the "
                            "controllers itself")
        if problems:
            raise ConfigurationError(problems, "compare")

    @property
    def layout(self) -> Layout:
        """The DOF layout of the scenario (3 DOF without one)."""
        return layout_of(self.scenario.mission) if self.scenario is not None else PLANAR

    def _scenario_noise(self) -> bool:
        return self.scenario is not None and _noise_enabled(self.scenario.mission)

    def base_scenario(self):
        """The scenario every controller runs (duration override applied)."""
        sc = self.scenario if self.scenario is not None else Scenario(mission=paper_scenario(), name="reproduction")
        if self.duration is not None:
            sc = replace(sc, mission=replace(sc.mission, duration=float(self.duration)))
        return sc

    @property
    def noisy(self) -> bool:
        return self.noise or self._scenario_noise()

    def seed_list(self) -> list:
        """The noise seeds run per controller: 0 .. seeds-1 with noise, else [None] (the scenario as it is,
        including its own seed when it has noise and one run is asked for)."""
        return list(range(self.seeds)) if self.noisy and (self.noise or self.seeds > 1) else [None]


@dataclass(frozen=True)
class CompareTask:
    """One run: a controller, a seed (None: the scenario's noise setting) and the system to run."""

    index: int
    label: str
    seed: int | None
    system: object = field(repr=False)      # master.System
    experiment: object = field(repr=False)  # master.Experiment
    keep_signals: bool = False
    layout: Layout = field(default=PLANAR, repr=False)   # the DOF set
    step_timeout: float | None = None


def error_line(err) -> str:
    """One line for a table: the error's first line and, for an FMU call failure, the FMU's own last log
    line (what ``run`` prints), e.g. ``FMU 'controller' fmi2DoStep ... | FMU log: theta_hat left ...``."""
    if err is None:
        return ""
    lines = str(err).strip().splitlines()
    text = lines[0] if lines else type(err).__name__
    log = [str(x).strip() for x in (getattr(err, "log", None) or ()) if str(x).strip()]
    if log and log[-1] not in text:
        text += f" | FMU log: {log[-1]}"
    return text


def run_compare_task(task: CompareTask) -> dict:
    """Run one task (in a pool worker or here); never raises. {index, label, seed, status, error, J..., signals}."""
    row = {"index": task.index, "label": task.label, "seed": task.seed, "status": "failed", "error": ""}
    try:
        res = run_maybe_watched(task.system, task.experiment, task.step_timeout)
        row["status"] = res.status
        row["error"] = error_line(res.error)
        sig = {"t": np.asarray(res.time)}
        smap = task.layout.signal_map(0)
        for name in recorded(task.layout):
            sig[name] = np.asarray(res["{}.{}".format(*smap[name])])
        if res.status == RunStatus.OK and len(res.time) > 1:
            row.update(task.layout.indices(sig))
        if task.keep_signals:
            row["signals"] = sig
    except Exception as exc:  # noqa: BLE001 -- a failing run is a cell of the table, not the end of the comparison
        row["status"], row["error"] = "failed", f"{type(exc).__name__}: {exc}".splitlines()[0]
    return row


def _task_died(task: CompareTask, proc) -> dict:
    return {"index": task.index, "label": task.label, "seed": task.seed, "status": "worker-died",
            "error": f"the worker process died while running this run (exit code {proc.exitcode})"}


def build_tasks(cfg: CompareConfig, fmus: dict) -> list[CompareTask]:
    """The runs of ``cfg``, controllers outermost, seeds innermost; refuses misfitting FMUs first."""
    problems = []
    for spec in cfg.controllers:
        if spec.fmu is not None and Path(spec.fmu).is_dir():
            problems.append(f"--controller {spec.label}={spec.fmu}: {spec.fmu!r} is a folder, not an FMU file "
                            "(build it with auv-cosim build-fmus --source, then give the .fmu)")
        elif spec.fmu is not None:
            problems += controller_problems(spec.fmu, fmus, spec.label, cfg.layout)
    if problems:
        raise ConfigurationError(problems + [f"the controller interface is described in {INTERFACE_DOC}"],
                                 "compare: controller interface")
    sc = cfg.base_scenario()
    seeds = cfg.seed_list()
    lay = cfg.layout
    smap = lay.signal_map(0)
    record = tuple(smap[n] for n in recorded(lay))
    controller = lay.instance("controller")
    tasks = []
    for spec in cfg.controllers:
        for j, seed in enumerate(seeds):
            mission = sc.mission
            if seed is not None:
                mission = _with_seed(mission, seed)
            if spec.case is not None:
                mission = mission.with_case(spec.case)
            system = scenario_system(replace(sc, mission=mission), fmus)
            bounds = dict(sc.bounds)
            if spec.fmu is not None:
                system = system.replace_component(controller, str(Path(spec.fmu).resolve()), {})
                bounds = {k: b for k, b in bounds.items() if k[0] != controller}
            rec = record + tuple(k for k in bounds if k not in record)
            exp = Experiment(stop_time=mission.duration, step_size=mission.step, algorithm=sc.algorithm,
                             record=rec, bounds=bounds, logging_on=True)
            tasks.append(CompareTask(len(tasks), spec.label, seed, system, exp, keep_signals=j == 0, layout=lay,
                                     step_timeout=cfg.step_timeout))
    return tasks


@dataclass
class CompareResult:
    """Rows of every run, the table {index: {label: (mean, half-width or None, note)}}, written files."""

    config: CompareConfig
    rows: list
    table: dict
    files: list = field(default_factory=list)
    wall_time: float = 0.0
    stopped_by: str | None = None     # the signal that interrupted the comparison
    not_done: list = field(default_factory=list)   # (label, seed) of the runs not done then

    @property
    def failed(self) -> list:
        return [r for r in self.rows if r["status"] != "ok"]


def summarise(rows: list, labels: list, names: tuple = INDEX_NAMES) -> dict:
    """{index: {label: (mean, 95 % half-width or None, note)}} over the finished runs of each controller;
    ``note`` counts the runs that did not finish (mean NaN when none did)."""
    from scipy.stats import t as student   # here: the comparison's workers need no scipy.stats (~0.3 s)

    table = {}
    for name in names:
        table[name] = {}
        for label in labels:
            mine = [r for r in rows if r["label"] == label]
            ok = np.array([r[name] for r in mine if r["status"] == "ok"])
            bad = {}
            for r in mine:
                if r["status"] != "ok":
                    bad[r["status"]] = bad.get(r["status"], 0) + 1
            note = ", ".join(f"{n} {s}" for s, n in sorted(bad.items()))
            mean = float(ok.mean()) if len(ok) else math.nan
            half = None
            if len(mine) > 1:
                half = (float(student.ppf(0.975, len(ok) - 1) * ok.std(ddof=1) / math.sqrt(len(ok)))
                        if len(ok) >= 2 else math.nan)
            table[name][label] = (mean, half, note)
    return table


def table_csv(table: dict, labels: list, seeds: int) -> str:
    """compare.csv: ``index`` then a column per controller (``<label> mean``, ``<label> ci95`` with seeds > 1)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    head = ["index"]
    for label in labels:
        head += [label] if seeds == 1 else [f"{label} mean", f"{label} ci95"]
    w.writerow(head)
    for name in table:
        line = [name]
        for label in labels:
            mean, half, note = table[name][label]
            cell = repr(mean) if math.isfinite(mean) else (note or "nan")
            line += [cell] if seeds == 1 else [cell, repr(half) if half is not None and math.isfinite(half) else ""]
        w.writerow(line)
    return buf.getvalue()


def _cell_md(mean, half, note) -> str:
    if not math.isfinite(mean):
        return note or "—"
    text = f"{mean:.4g}" + (f" ± {half:.2g}" if half is not None and math.isfinite(half) else "")
    return text + (f" ({note})" if note else "")


def markdown(result: CompareResult, scenario_name: str, paper: dict | None) -> str:
    cfg = result.config
    labels = [s.label for s in cfg.controllers]
    sc = cfg.base_scenario()
    m = sc.mission
    lines = [f"# Controller comparison: {scenario_name}", ""]
    seeds = cfg.seed_list()
    noise = (f"noise (51)-(54) on, seeds {seeds[0]}..{seeds[-1]}" if seeds != [None] else
             "noise as the scenario sets it" if cfg.noisy else "no noise")
    lines += [f"{m.duration:g} s at {1 / m.step:g} Hz ({m.n_steps} samples), {sc.algorithm.value} master, "
              f"parameter set `{m.parameter_set}`, {noise}. Indices over samples 1..N on the true states.", ""]
    lines += ["| controller | what |", "|---|---|"]
    for s in cfg.controllers:
        lines.append(f"| {s.label} | " + (f"built-in `{s.case.name.lower()}` ({s.case.label})" if s.case is not None
                                         else f"FMU `{s.fmu}`") + " |")
    lines += ["", "| index | " + " | ".join(labels) + (" | paper (same case) |" if paper else " |"),
              "|---|" + "---|" * (len(labels) + (1 if paper else 0))]
    for name, unit in ((n, INDEX_UNITS[n]) for n in result.table):
        cells = [_cell_md(*result.table[name][label]) for label in labels]
        extra = ""
        if paper:
            refs = [f"{s.label}: {paper[name][s.case]}" for s in cfg.controllers
                    if s.case is not None and paper[name].get(s.case) is not None]
            extra = " | " + ("; ".join(refs) if refs else "—")
        lines.append(f"| {name} [{unit}] | " + " | ".join(cells) + extra + " |")
    if cfg.seeds > 1:
        lines += ["", f"Mean ± 95 % confidence half-width (Student t) over {cfg.seeds} seeds."]
    if result.stopped_by:
        lines[2:2] = [f"**Interrupted** by {result.stopped_by}: {len(result.rows)} of "
                      f"{len(result.rows) + len(result.not_done)} runs finished; the table holds those only. "
                      "Not done: " + not_done_text(result.not_done) + ".", ""]
    bad = result.failed
    if bad:
        lines += ["", "Runs that did not finish:", ""]
        lines += [f"- {r['label']} (seed {r['seed']}): {r['status']}: {r['error']}" for r in bad]
    lines += ["", "![tracking errors](compare_errors.png)", "", "![tau](compare_tau.png)", "",
              f"Controller interface: {INTERFACE_DOC} in the repository.", ""]
    return "\n".join(lines)


#: The panels of the two figures, per DOF set: (file, ((y label, signals -> curve), ...)). The 6-DOF
#: desired states are the controlled coordinates' (rate_d0 = u_d, pos_d2 = z_d, pos_d4 = theta_d, pos_d5 = psi_d).
FIGURES = {
    3: (("compare_errors.png", (("u~ [m/s]", lambda s: s["u"] - s["u_d"]),
                                ("v~ [m/s]", lambda s: s["v"] - s["v_d"]),
                                ("r~ [deg/s]", lambda s: np.degrees(s["r"] - s["r_d"])),
                                ("psi~ [deg]", lambda s: np.degrees(wrap_angle(s["psi"] - s["psi_d"]))))),
        ("compare_tau.png", (("tau_X [N]", lambda s: s["tau_X"]), ("tau_Y [N]", lambda s: s["tau_Y"]),
                             ("tau_N [N m]", lambda s: s["tau_N"])))),
    6: (("compare_errors.png", (("u~ [m/s]", lambda s: s["u"] - s["rate_d0"]),
                                ("z~ [m]", lambda s: s["z"] - s["pos_d2"]),
                                ("theta~ [deg]", lambda s: np.degrees(s["theta"] - s["pos_d4"])),
                                ("psi~ [deg]", lambda s: np.degrees(wrap_angle(s["psi"] - s["pos_d5"]))))),
        ("compare_tau.png", (("tau_X [N]", lambda s: s["tau_X"]), ("tau_Z [N]", lambda s: s["tau_Z"]),
                             ("tau_M [N m]", lambda s: s["tau_M"]), ("tau_N [N m]", lambda s: s["tau_N"])))),
}


def figures(rows: list, labels: list, out: Path, dof: int = 3) -> list[Path]:
    plt = pyplot()
    runs = {r["label"]: r["signals"] for r in rows if "signals" in r and len(r["signals"]["t"]) > 1}
    files = []
    specs = FIGURES[dof]
    for fname, panels in specs:
        fig, axes = plt.subplots(len(panels), 1, figsize=(8, 2.2 * len(panels)), sharex=True)
        for ax, (ylabel, f) in zip(axes, panels):
            for label in labels:
                if label in runs:
                    ax.plot(runs[label]["t"], f(runs[label]), label=label, lw=0.9)
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
        if runs:
            axes[0].legend(fontsize="small", ncol=min(len(labels), 5))
        axes[-1].set_xlabel("t [s]")
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)
        files.append(out / fname)
    return files


def compare(cfg: CompareConfig, out_dir=None, fmu_dir=None, progress=None, inputs=(),
            formats: tuple = ()) -> CompareResult:
    """Run the comparison; with ``out_dir`` write compare.csv, compare.md and the figures there (checked
    and locked before anything runs; ``inputs``: files the output may not be), and for each of
    ``formats``: ``"mat"`` compare.mat (MATLAB: the table and each controller's signals of its first
    seed), ``"html"`` compare.html (those signals, interactive, offline; needs plotly). Interrupted (a
    signal, see :func:`.cosim.pool.run_batch`): the runs that finished are written, marked, the others
    listed."""
    if formats and out_dir is None:
        raise ConfigurationError(f"the {', '.join(formats)} results need an output folder (--out DIR)", "output")
    if "html" in formats:
        require("plotly", "--html")
    t0 = time.perf_counter()
    inputs = tuple(inputs) + tuple(s.fmu for s in cfg.controllers if s.fmu is not None)
    with contextlib.ExitStack() as stack:
        out = OutputDir(out_dir, inputs=inputs) if out_dir is not None else None     # checked first
        fmus = {k: str(v) for k, v in ensure_fmus(fmu_dir).items()}   # built here, once: workers only load
        tasks = build_tasks(cfg, fmus)       # a misfitting controller FMU is refused before the folder exists
        if out is not None:
            stack.enter_context(out)         # locked before the first run
        batch = run_batch(tasks, run_compare_task, _task_died, worker_count(cfg.workers, len(tasks)),
                          progress=progress)
        rows = {row["index"]: row for row in batch.rows}
        ordered = [rows[t.index] for t in tasks if t.index in rows]
        labels = [s.label for s in cfg.controllers]
        result = CompareResult(cfg, ordered, summarise(ordered, labels, cfg.layout.index_names), stopped_by=batch.stopped_by,
                               not_done=[(t.label, t.seed) for t in batch.not_done])
        if out is not None:
            folder = out.staging_folder()
            mark = batch.mark(len(tasks), not_done_text(result.not_done)) if result.stopped_by else ""
            (folder / "compare.csv").write_text(mark + table_csv(result.table, labels, cfg.seeds))
            figures(ordered, labels, folder, cfg.layout.dof)
            sc = cfg.base_scenario()
            (folder / "compare.md").write_text(markdown(result, sc.name, _paper_reference(cfg)))
            runs = {r["label"]: r["signals"] for r in ordered if "signals" in r}
            if "mat" in formats:
                table = {name: {label: cell[0] for label, cell in cells.items()}
                         for name, cells in result.table.items()}
                half = {name: {label: cell[1] for label, cell in cells.items()} for name, cells in result.table.items()}
                write_table_mat((), [], folder / "compare.mat", {
                    "controllers": labels, "indices": table, "indices_half_width": half, "seeds": cfg.seeds,
                    "signals": runs, "scenario": {"name": sc.name, "mission": sc.mission}})
            if "html" in formats:
                write_html({label: _as_result(sig, cfg.layout) for label, sig in runs.items()}, folder / "compare.html",
                           f"{sc.name}: {', '.join(labels)}")
            result.files = out.commit()
    result.wall_time = time.perf_counter() - t0
    return result


def not_done_text(not_done: list) -> str:
    """[(label, seed), ...] -> 'pd seeds 6-39; dcal_adaptive seeds 0-39' (seed None: the one run)."""
    by: dict = {}
    for label, seed in not_done:
        by.setdefault(label, []).append(seed)
    return "; ".join(label if seeds == [None] else f"{label} seeds {ranges(s for s in seeds if s is not None)}"
                     for label, seeds in by.items())


def _as_result(sig: dict, layout: Layout) -> SimpleNamespace:
    """A controller's kept signals (short names, "t" first) in a result's form: names, time, values."""
    names = [n for n in sig if n != "t"]
    smap = layout.signal_map(0)
    return SimpleNamespace(names=["{}.{}".format(*smap[n]) for n in names], time=sig["t"],
                           values=np.column_stack([sig[n] for n in names]))


def _paper_reference(cfg: CompareConfig) -> dict | None:
    """The paper's Table 1 (no noise) or 2 (noise) cell of each built-in paper case, on the reproduction's
    scenario only (elsewhere the paper has no number to compare with)."""
    if cfg.scenario is not None:
        return None
    src = PAPER_TABLE2 if cfg.noisy else PAPER_TABLE1
    return {name: {case: (src[name][i] if src[name][i] is not None else "par. drift")
                   for i, case in enumerate(CASES)} for name in INDEX_NAMES}


# --------------------------------------------------------------------------------------------
# Command line: auv-cosim compare [--scenario FILE] [--noise] [--seeds N] --controller NAME[=FMU] ... [--out DIR]
# --------------------------------------------------------------------------------------------

def add_compare_arguments(parser) -> None:
    """The options of ``auv-cosim compare`` on an argparse (sub)parser."""
    parser.add_argument("--controller", action="append", default=[], metavar="NAME[=FMU]", required=True,
                        help=f"a built-in controller ({', '.join(BUILTIN)}) or LABEL=path/to/controller.fmu "
                             f"(the interface: {INTERFACE_DOC}); repeat for each controller")
    parser.add_argument("--scenario", metavar="FILE", help="scenario TOML file (default: the reproduction's)")
    parser.add_argument("--noise", action="store_true", help="switch the measurement noise (51)-(54) on")
    parser.add_argument("--seeds", type=limits.count(1, MAX_SEEDS), default=1, metavar="N",
                        help=f"with --noise: run seeds 0..N-1 and report mean and 95 %% confidence half-width "
                             f"(at most {MAX_SEEDS})")
    parser.add_argument("--duration", type=limits.duration, metavar="S", help="override the scenario's duration (s)")
    parser.add_argument("--out", default="compare", metavar="DIR",
                        help="write compare.csv, compare.md and the figures here (default: ./compare)")
    parser.add_argument("--workers", type=limits.workers, default=None, help="worker processes (default: CPU count)")
    parser.add_argument("--fmu-dir", metavar="DIR", help="where the five FMUs are built (default as for build-fmus)")
    limits.add_step_timeout(parser)
    parser.add_argument("--format", action="append", default=[], choices=["csv", "mat"],
                        help="mat: also write compare.mat (MATLAB: the table, each controller's signals, the "
                             "scenario); csv is always written")
    parser.add_argument("--html", action="store_true",
                        help="also write compare.html: each controller's signals, interactive, offline (plotly)")


def compare_command(args) -> int:
    """Run ``auv-cosim compare``: 0 if every run finished, 1 if some did not, 2 on a bad configuration."""
    try:
        scenario = load_scenario(args.scenario) if args.scenario else None
        cfg = CompareConfig(tuple(args.controller), scenario, noise=args.noise, seeds=args.seeds,
                            duration=args.duration, workers=args.workers, step_timeout=args.step_timeout)
        formats = tuple(dict.fromkeys([f for f in args.format if f != "csv"] + (["html"] if args.html else [])))
        with stop_on_signals():
            res = compare(cfg, args.out, args.fmu_dir, inputs=(args.scenario,), formats=formats)
    except ConfigurationError as exc:
        print(f"auv-cosim compare: {exc}", file=sys.stderr)
        return 2
    labels = [s.label for s in cfg.controllers]
    lines = {}
    for name in res.table:
        lines[name] = []
        for label in labels:
            mean, half, note = res.table[name][label]
            text = f"{mean:.4g}" if math.isfinite(mean) else (note or "nan")
            lines[name].append(text + (f" ± {half:.2g}" if half is not None and math.isfinite(half) else ""))
    width = 2 + max(len(x) for x in labels + [c for cells in lines.values() for c in cells])
    print(f"{'index':<8}" + "".join(f"{x:>{width}}" for x in labels))
    for name, cells in lines.items():
        print(f"{name:<8}" + "".join(f"{c:>{width}}" for c in cells))
    print(f"{len(res.rows)} runs in {res.wall_time:.1f} s -> {args.out}/compare.csv, compare.md, "
          "compare_errors.png, compare_tau.png")
    for r in res.failed:
        print(f"{r['label']} (seed {r['seed']}): {r['status']}: {r['error']}", file=sys.stderr)
    if res.stopped_by:
        print(f"auv-cosim compare: interrupted by {res.stopped_by}: {len(res.rows)} runs written (marked "
              f"interrupted), {len(res.not_done)} not done: {not_done_text(res.not_done)}", file=sys.stderr)
        return exit_status(res.stopped_by)
    return 0 if not res.failed else 1
