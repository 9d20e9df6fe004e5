"""What a network link between the controller and the plant does to the laws: ``auv-cosim hil-study``.

``auv-cosim hil-study --out DIR [--full] [--duration S] [--workers N]`` runs the reproduction's mission
(:func:`.reproduce.paper_scenario`) through the five FMUs for ASB and DCAL, adaptive and perfect, and the
PD baseline, with the controller -> plant link (tau) delayed by 0, 1, 2, ... communication steps, with
jitter and with drops (the core's link effects, :mod:`auvcosim.orchestrator.cosim.links`), without and
with the measurement noise (51)-(54), on the core's process pool; and sets the delay at which each law
loses the mission beside the delay margin predicted from the linearised loop (:mod:`.hil_margins`).

A law *loses the mission* at a delay when its run diverges (a state non-finite, |r| > 1 rad/s or
|u|, |v| > 10 m/s: :data:`LOSS_BOUNDS`) or its heading error's mean square J_psi exceeds that of its own
run without delay by more than :data:`LOSS_J_PSI` deg^2 (10 deg RMS more) and is more than twice it. (PD
holds a steady heading error of about -170 deg on this mission even without a link -- the Munk moment it
does not compensate, tests/auv/test_pd_baseline.py -- so for PD only the loss of control counts.)

Written into DIR (checked and locked before anything runs, staged and published together,
:class:`~auvcosim.orchestrator.cosim.output.OutputDir`): ``hil.csv`` (one row per run), ``margins.csv``
(measured and predicted per law), ``fig_delay.png``, ``fig_jitter_drop.png`` and ``report.md``. A SIGINT or
SIGTERM stops the study within a second or two (the commands' one interruption rule,
:func:`~auvcosim.orchestrator.cosim.pool.run_batch`): only ``hil.csv`` is published, with the runs that
finished and a first line ``# interrupted by SIGTERM: k of n runs finished; not done: runs ...``; the command
exits 128 + the signal. ``--step-timeout S``: each run under the watchdog, a hung FMU costs only its run
(status ``timeout``, the FMU named).
"""
from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path


from auvcosim.models import sensors as sn
from auvcosim.models.indices import INDEX_NAMES
from auvcosim.orchestrator.auv.auv_system import auv_system, ensure_fmus, signals_and_indices
from auvcosim.orchestrator.auv.layout import INDEX_SIGNALS, SIGNAL_MAP
from auvcosim.orchestrator.auv.mission import ControllerCase, MissionConfig
from auvcosim.orchestrator.auv.plots import pyplot  # the project's one matplotlib set-up (Agg)
from auvcosim.orchestrator.cosim.errors import ConfigurationError, Interrupted
from auvcosim.orchestrator.cosim import limits
from auvcosim.orchestrator.cosim.master import Experiment, LinkEffect
from auvcosim.orchestrator.cosim.output import OutputDir
from auvcosim.orchestrator.cosim.pool import ranges, run_batch, worker_count
from auvcosim.orchestrator.cosim.watchdog import run_maybe_watched

from . import hil_margins as hm
from .reproduce import paper_scenario

#: divergence bounds of every run: beyond them the vehicle is out of control (the run stops)
LOSS_BOUNDS = {("plant", "r"): 1.0, ("plant", "u"): 10.0, ("plant", "v"): 10.0}
#: a run whose J_psi exceeds its law's zero-delay J_psi by more than this [deg^2] has lost the mission
LOSS_J_PSI = 100.0
#: the link every effect of the study sits on
LINK = (("controller",), ("plant",))
#: the longest delay a study scans [steps]
MAX_DELAY = 50
RECORDED = ("x", "y") + INDEX_SIGNALS


@dataclass(frozen=True)
class HilConfig:
    """The grid of the study. ``delays`` None: 0 .. the largest predicted failing delay + 2."""

    duration: float = 200.0
    delays: tuple | None = None
    jitter: tuple = (0.2, 0.5)          # jitter probabilities (delay 0)
    jitter_max_steps: int = 2
    drops: tuple = (0.2, 0.5)           # drop rates (delay 0)
    noise: tuple = (False, True)
    cases: tuple = tuple(ControllerCase)
    seed: int = 0                       # the link's random stream
    workers: int | None = None
    step_timeout: float | None = None   # s: each run under the watchdog (a hung FMU costs only its run)

    def __post_init__(self):
        problems = []
        if isinstance(self.duration, bool) or not isinstance(self.duration, (int, float)) or not self.duration > 0:
            problems.append(f"duration = {self.duration!r} s must be > 0")
        if self.delays is not None:
            if not self.delays or any(isinstance(d, bool) or not isinstance(d, int) or not 0 <= d <= MAX_DELAY
                                      for d in self.delays):
                problems.append(f"delays = {self.delays!r} must be integers in [0, {MAX_DELAY}] steps")
            elif 0 not in self.delays:
                problems.append(f"delays = {self.delays!r} must include 0 (the reference of every law)")
        for name, hi in (("jitter", 1.0), ("drops", 1.0)):
            vals = getattr(self, name)
            if any(isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= hi for v in vals):
                problems.append(f"{name} = {vals!r} must be numbers in (0, {hi:g}]")
        if any(v >= 1 for v in self.drops):
            problems.append(f"drops = {self.drops!r}: a drop rate must be < 1")
        if isinstance(self.jitter_max_steps, bool) or not isinstance(self.jitter_max_steps, int) \
                or not 1 <= self.jitter_max_steps <= MAX_DELAY:
            problems.append(f"jitter_max_steps = {self.jitter_max_steps!r} must be an integer in [1, {MAX_DELAY}]")
        if not self.cases:
            problems.append("cases is empty")
        if not self.noise:
            problems.append("noise is empty (False, True or both)")
        if self.workers is not None and (isinstance(self.workers, bool) or not isinstance(self.workers, int)
                                         or self.workers < 1):
            problems.append(f"workers = {self.workers!r} must be an integer >= 1")
        if self.step_timeout is not None and (isinstance(self.step_timeout, bool)
                                              or not isinstance(self.step_timeout, (int, float))
                                              or not 0 < self.step_timeout <= limits.MAX_STEP_TIMEOUT):
            problems.append(f"step_timeout = {self.step_timeout!r} s must be in (0, {limits.MAX_STEP_TIMEOUT:g}]")
        if problems:
            raise ConfigurationError(problems, "hil-study")

    @classmethod
    def full(cls, **changes) -> "HilConfig":
        """The full grid: the 400 s mission, delays 0 .. 10, five jitter probabilities and drop rates."""
        grid = dict(duration=400.0, delays=tuple(range(11)), jitter=(0.1, 0.2, 0.3, 0.5, 0.7),
                    drops=(0.1, 0.2, 0.3, 0.5, 0.7))
        grid.update(changes)
        return cls(**grid)


def mission(case: ControllerCase, noise: bool, duration: float) -> MissionConfig:
    m = paper_scenario().with_case(case, duration=float(duration))
    return replace(m, sensors=sn.PAPER_NOISE) if noise else m


def predictions(cases, duration: float = 200.0) -> dict:
    """{case: {"yaw": Margin, "surge": Margin, "all": failing delay with every channel delayed}}."""
    out = {}
    for case in cases:
        loop = hm.mission_loop(mission(case, False, duration))
        out[case] = {"yaw": hm.loop_margin(loop, hm.CHANNELS["yaw"]),
                     "surge": hm.loop_margin(loop, hm.CHANNELS["surge"]),
                     "all": hm.failing_delay(loop)}
    return out


@dataclass(frozen=True)
class HilTask:
    """One run: the case, the noise, the link's effect, and the system to run."""

    index: int
    case: ControllerCase
    noise: bool
    kind: str                     # "delay", "jitter" or "drop"
    effect: LinkEffect
    system: object = field(repr=False)
    experiment: object = field(repr=False)
    step_timeout: float | None = None


def build_tasks(cfg: HilConfig, fmus: dict, delays) -> list[HilTask]:
    grid = [("delay", LinkEffect(delay_steps=d, seed=cfg.seed)) for d in delays]
    grid += [("jitter", LinkEffect(jitter_probability=float(p), jitter_max_steps=cfg.jitter_max_steps, seed=cfg.seed))
             for p in cfg.jitter]
    grid += [("drop", LinkEffect(drop_rate=float(p), seed=cfg.seed)) for p in cfg.drops]
    record = tuple(SIGNAL_MAP[n] for n in RECORDED)
    tasks = []
    for noise in cfg.noise:
        for case in cfg.cases:
            m = mission(case, noise, cfg.duration)
            plain = auv_system(m, fmus)
            exp = Experiment(stop_time=m.duration, step_size=m.step, record=record, bounds=dict(LOSS_BOUNDS),
                             logging_on=True)
            for kind, effect in grid:
                system = plain if effect.is_null else plain.with_link(*LINK, effect)
                tasks.append(HilTask(len(tasks), case, noise, kind, effect, system, exp, cfg.step_timeout))
    return tasks


def run_hil_task(task: HilTask) -> dict:
    """Run one task (in a pool worker or here); never raises."""
    row = _row(task)
    try:
        res = run_maybe_watched(task.system, task.experiment, task.step_timeout)
        row["status"] = str(res.status)
        row["error"] = "" if res.error is None else str(res.error).strip().splitlines()[0]
        row["wall_time_s"] = res.wall_time
        row["t_end"] = float(res.time[-1]) if len(res.time) else 0.0
        row.update(signals_and_indices(res)[1])
        for link in res.links:
            row["samples_dropped"] += link["dropped"]
            row["samples_late"] += link["late"]
            row["stale_steps"] += link["stale_steps"]
    except Exception as exc:  # noqa: BLE001 -- a failing run is a row of the table, not the end of the study
        row["status"], row["error"] = "failed", f"{type(exc).__name__}: {exc}".splitlines()[0]
    return row


def _row(task: HilTask) -> dict:
    """The row of ``task`` before it has run."""
    e = task.effect
    return {"index": task.index, "case": task.case.name.lower(), "noise": task.noise, "kind": task.kind,
            "delay_steps": e.delay_steps, "jitter_probability": e.jitter_probability,
            "jitter_max_steps": e.jitter_max_steps if e.jitter_probability else 0, "drop_rate": e.drop_rate,
            "seed": e.seed, "status": "failed", "error": "", "wall_time_s": 0.0,
            "samples_dropped": 0, "samples_late": 0, "stale_steps": 0, "t_end": 0.0}


def _task_died(task: HilTask, proc) -> dict:
    row = _row(task)
    row.update(status="worker-died", error=f"the worker process died while running this run (exit code {proc.exitcode})")
    return row


def mark_lost(rows: list) -> None:
    """Set ``lost`` on every row: diverged (or failed), or J_psi beyond both the law's zero-delay J_psi +
    LOSS_J_PSI and twice it."""
    ref = {(r["case"], r["noise"]): r.get("J_psi") for r in rows
           if r["kind"] == "delay" and r["delay_steps"] == 0 and r["status"] == "ok"}
    for r in rows:
        base = ref.get((r["case"], r["noise"]))
        worse = base is not None and r.get("J_psi", math.inf) > max(base + LOSS_J_PSI, 2.0 * base)
        r["lost"] = r["status"] != "ok" or worse


def measured_failing_delay(rows: list, case: str, noise: bool) -> int | None:
    """The smallest delay of the scan at which ``case`` lost the mission; None if it never did."""
    lost = sorted(r["delay_steps"] for r in rows
                  if r["kind"] == "delay" and r["case"] == case and r["noise"] == noise and r["lost"])
    return lost[0] if lost else None


COLUMNS = ("case", "noise", "kind", "delay_steps", "jitter_probability", "jitter_max_steps", "drop_rate", "seed",
           "status", "lost") + INDEX_NAMES + ("samples_dropped", "samples_late", "stale_steps", "t_end", "wall_time_s",
                                              "error")


def rows_csv(rows: list) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for r in rows:
        w.writerow([repr(r[c]) if isinstance(r.get(c), float) else r.get(c, "") for c in COLUMNS])
    return buf.getvalue()


@dataclass
class HilResult:
    config: HilConfig
    rows: list
    delays: tuple
    predicted: dict
    measured: dict            # {(case, noise): failing delay or None}
    wall_time: float = 0.0
    files: list = field(default_factory=list)

    @property
    def failed(self) -> list:
        """Runs that failed for a reason other than the study's finding (errors, a worker that died)."""
        return [r for r in self.rows if r["status"] not in ("ok", "diverged")]


def margins_csv(res: HilResult) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["case", "measured_failing_delay_no_noise", "measured_failing_delay_noise",
                "predicted_failing_delay_all_channels", "yaw_delay_margin_steps", "yaw_phase_margin_deg",
                "yaw_crossover_rad_s", "surge_delay_margin_steps", "surge_phase_margin_deg", "surge_crossover_rad_s"])
    for case, p in res.predicted.items():
        m = [res.measured.get((case.name.lower(), n)) for n in (False, True)]
        w.writerow([case.name.lower()] + [("" if x is None else x) for x in m] + [p["all"]]
                   + [repr(round(float(v), 6)) for k in ("yaw", "surge")
                      for v in (p[k].delay_steps, math.degrees(p[k].phase_margin), p[k].crossover)])
    return buf.getvalue()


def figures(res: HilResult, out: Path) -> list[Path]:
    plt = pyplot()
    rows, cfg = res.rows, res.config
    colours = dict(zip(ControllerCase, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    files = []
    fig, axes = plt.subplots(1, len(cfg.noise), figsize=(6.5 * len(cfg.noise), 4.2), squeeze=False)
    for ax, noise in zip(axes[0], cfg.noise):
        for case in cfg.cases:
            mine = sorted((r for r in rows if r["kind"] == "delay" and r["case"] == case.name.lower()
                           and r["noise"] == noise), key=lambda r: r["delay_steps"])
            ok = [r for r in mine if r["status"] == "ok"]
            ax.semilogy([r["delay_steps"] for r in ok], [max(r["J_psi"], 1e-6) for r in ok], "o-", ms=4,
                        color=colours[case], label=case.label)
            top = 1e5 * 1.7 ** list(cfg.cases).index(case)     # diverged: above the plot's data, one row per law
            for r in mine:
                if r["lost"]:
                    ax.plot(r["delay_steps"], max(r.get("J_psi", top), 1e-6) if r["status"] == "ok" else top, "x",
                            ms=9, mew=2, color=colours[case])
            p = res.predicted[case]["all"]
            if p >= 0:
                ax.axvline(p - 0.04 * list(cfg.cases).index(case), color=colours[case], ls=":", lw=1.2)
        ax.set_title(f"controller -> plant delay, {'noise (51)-(54)' if noise else 'no noise'}")
        ax.set_xlabel("delay [communication steps of 0.5 s]")
        ax.set_ylabel("J_psi [deg^2]  (x: mission lost; >= 1e5: diverged)")
        ax.grid(alpha=0.3, which="both")
    axes[0][0].legend(fontsize="small")
    fig.suptitle("dotted: failing delay predicted by the linearised loop (all channels delayed)", fontsize="small")
    fig.tight_layout()
    path = out / "fig_delay.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)
    fig, axes = plt.subplots(2, len(cfg.noise), figsize=(6.5 * len(cfg.noise), 7.5), squeeze=False)
    for j, noise in enumerate(cfg.noise):
        for i, (kind, key, label) in enumerate((("jitter", "jitter_probability",
                                                 f"jitter probability (1..{cfg.jitter_max_steps} steps late)"),
                                                ("drop", "drop_rate", "drop rate (hold last value)"))):
            ax = axes[i][j]
            for case in cfg.cases:
                zero = [r for r in rows if r["kind"] == "delay" and r["delay_steps"] == 0
                        and r["case"] == case.name.lower() and r["noise"] == noise]
                mine = zero + sorted((r for r in rows if r["kind"] == kind and r["case"] == case.name.lower()
                                      and r["noise"] == noise), key=lambda r: r[key])
                xs = [r[key] for r in mine]
                top = 1e5 * 1.7 ** list(cfg.cases).index(case)
                ys = [max(r["J_psi"], 1e-6) if r["status"] == "ok" else top for r in mine]
                ax.semilogy(xs, ys, "o-", ms=4, color=colours[case], label=case.label)
                for r, x, y in zip(mine, xs, ys):
                    if r["lost"]:
                        ax.plot(x, y, "x", ms=9, mew=2, color=colours[case])
            ax.set_xlabel(label)
            ax.set_ylabel("J_psi [deg^2]  (x: mission lost; >= 1e5: diverged)")
            ax.set_title(f"{kind}, {'noise' if noise else 'no noise'}")
            ax.grid(alpha=0.3, which="both")
    axes[0][0].legend(fontsize="small")
    fig.tight_layout()
    path = out / "fig_jitter_drop.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    files.append(path)
    return files


def _fmt_delay(d) -> str:
    return "not lost" if d is None else f"{d}"


def report(res: HilResult) -> str:
    cfg = res.config
    m0 = mission(cfg.cases[0], False, cfg.duration)
    n_runs = len(res.rows)
    L = ["# What a controller -> plant link does to ASB, DCAL and PD", "",
         f"Produced by `auv-cosim hil-study` in {res.wall_time:.1f} s: {n_runs} co-simulations of the five FMUs "
         f"(Gauss-Seidel master, {1 / m0.step:g} Hz) on a process pool. Mission: the reproduction's zig-zag "
         f"(u_c = {m0.u_c} m/s, v_c = {m0.v_c} m/s, parameter set `{m0.parameter_set}`), {cfg.duration:g} s, "
         f"paper gains (Lambda = 0.1, K_D = 5000), theta^(0) = {m0.theta0_factor} theta in the adaptive cases; "
         f"noise {'off and on' if len(cfg.noise) == 2 else ('on' if cfg.noise[0] else 'off')} "
         "((51)-(54), seed 0).", "",
         "**The paper says nothing about delays.** Its controllers are sampled at 2 Hz and their command is "
         "applied over the next sample (a zero-order hold, as here without a link effect); transport delay, "
         "jitter and lost samples between the controller and the vehicle are not discussed, and no margin is "
         "given. This study adds: the delay in communication steps at which each law loses the mission, "
         "measured through the FMUs, beside the delay margin of the linearised sampled loop; and what jitter "
         "and drops (with hold-last-value) cost at zero delay.", "",
         "The link effects act on tau (controller -> plant) only: a sample of delay d computed at t_k "
         "reaches the plant at t_k+d; jitter makes a sample arrive 1.."
         f"{cfg.jitter_max_steps} steps later with the given probability; a dropped sample leaves the plant "
         "holding the previous tau. The schedules are seeded (seed "
         f"{cfg.seed}), so the study is repeatable bit for bit.", "",
         f"A law **loses the mission** when its run diverges (non-finite, |r| > {LOSS_BOUNDS[('plant', 'r')]:g} "
         f"rad/s, |u| or |v| > {LOSS_BOUNDS[('plant', 'u')]:g} m/s) or its J_psi exceeds its own zero-delay "
         f"J_psi by more than {LOSS_J_PSI:g} deg^2 (10 deg RMS) and is more than twice it. PD holds a steady "
         "heading error of about -170 deg on this mission even without a link (it does not compensate the "
         "Munk moment; tests/auv/test_pd_baseline.py), so for PD only the loss of control counts.", "",
         "## Delay margins: measured and predicted", "",
         "| law | lost at delay (no noise) | lost at delay (noise) | predicted, all channels | yaw loop: PM, w_c, "
         "margin | surge loop: PM, w_c, margin |",
         "|---|---|---|---|---|---|"]
    for case, p in res.predicted.items():
        y, s = p["yaw"], p["surge"]
        meas = [res.measured.get((case.name.lower(), n)) for n in (False, True)]
        cells = [(_fmt_delay(x) if n in cfg.noise else "—") for x, n in zip(meas, (False, True))]
        L.append(f"| {case.label} | {cells[0]} | {cells[1]} | {p['all'] if p['all'] >= 0 else '> 100'} | "
                 f"{math.degrees(y.phase_margin):.1f}°, {y.crossover:.3g} rad/s, **{y.delay_steps:.2f} steps** "
                 f"({y.delay_s:.2f} s) | {math.degrees(s.phase_margin):.1f}°, {s.crossover:.3g} rad/s, "
                 f"**{s.delay_steps:.2f} steps** ({s.delay_s:.2f} s) |")
    L += ["", f"Scanned delays: {', '.join(str(d) for d in res.delays)} steps of {m0.step:g} s. \"not lost\": "
          "not lost within the scan.", "",
          "Prediction (orchestrator/study/hil_margins.py): the plant (`vehicle_rhs`) and the law "
          "(`controller_step`) linearised by central differences at straight cruise (u = u_c, v = v_c, r = 0), "
          "the plant discretised exactly with the zero-order hold at the communication step; per loop (tau_N: "
          "yaw, tau_X: surge, the other loops closed) the gain crossover w_c of L(e^{j w h}), its phase margin PM "
          "and the delay margin PM / w_c (an integer delay d adds the lag d w h, so that loop alone fails once "
          "d >= PM / (w_c h)); and the smallest d at which the loop with all three channels delayed has a pole "
          "on or outside the unit circle. The computation is checked on the sampled integrator k h / (z - 1), "
          "whose margin is known in closed form (1 step at k h = 1; tests/study/test_hil.py).", "",
          "Not in the linearisation: the LOS guidance through the positions and its reference model, the "
          "adaptation (held at theta^(0)), the turns, the noise, the drag away from cruise. DCAL (its regressor "
          "on desired states only) and PD have the same linear feedback (K_D on the velocity errors, Lambda K_D "
          "on the heading error), hence the same prediction; ASB's regressor holds the *measured* velocities "
          "(C(nu) nu_r, D(nu) nu_r) and its nu_r' holds -Lambda r~: both feed back through the delayed link.", ""]
    L += ["## Jitter and drops at zero delay (J_psi [deg^2])", "",
          "| law | noise | no effect | " + " | ".join(f"jitter {p:g}" for p in cfg.jitter) + " | "
          + " | ".join(f"drop {p:g}" for p in cfg.drops) + " |",
          "|---|---|---|" + "---|" * (len(cfg.jitter) + len(cfg.drops))]
    for noise in cfg.noise:
        for case in cfg.cases:
            def cell(kind, key=None, val=None):
                for r in res.rows:
                    if (r["case"] == case.name.lower() and r["noise"] == noise and r["kind"] == kind
                            and (key is None and r["delay_steps"] == 0 or key is not None and r[key] == val)):
                        if r["status"] != "ok":
                            return r["status"]
                        return f"{r['J_psi']:.4g}" + (" (lost)" if r["lost"] else "")
                return "—"
            L.append(f"| {case.label} | {'yes' if noise else 'no'} | {cell('delay')} | "
                     + " | ".join(cell("jitter", "jitter_probability", p) for p in cfg.jitter) + " | "
                     + " | ".join(cell("drop", "drop_rate", p) for p in cfg.drops) + " |")
    L += ["", "## Figures", "", "![J_psi against delay](fig_delay.png)", "",
          "![J_psi against jitter and drops](fig_jitter_drop.png)", "",
          "Every run is a row of `hil.csv` (its link statistics: samples dropped, late, steps holding a stale "
          "sample); `margins.csv` holds the table above.", ""]
    if res.failed:
        L += ["## Runs that failed", ""] + [f"- {r['case']}, noise {r['noise']}, {r['kind']}: {r['status']}: "
                                            f"{r['error']}" for r in res.failed] + [""]
    return "\n".join(L)


def hil_study(cfg: HilConfig, out_dir=None, fmu_dir=None, progress=None) -> HilResult:
    """Run the study; with ``out_dir`` write hil.csv, margins.csv, the figures and report.md there (the folder
    checked and locked before anything runs, the files published together at the end). A SIGINT or SIGTERM
    stops it (module docstring): the partial hil.csv is published, then :class:`Interrupted` is raised."""
    if out_dir is None:
        return _study(cfg, None, fmu_dir, progress)
    with OutputDir(out_dir) as out:      # checked and locked before any work
        return _study(cfg, out, fmu_dir, progress)


def _study(cfg: HilConfig, out: OutputDir | None, fmu_dir, progress) -> HilResult:
    t0 = time.perf_counter()
    predicted = predictions(cfg.cases, cfg.duration)
    delays = cfg.delays
    if delays is None:
        worst = max((p["all"] for p in predicted.values()), default=0)
        delays = tuple(range(0, min(max(worst, 0) + 3, MAX_DELAY + 1)))
    fmus = {k: str(v) for k, v in ensure_fmus(fmu_dir).items()}   # built here, once: workers only load
    tasks = build_tasks(cfg, fmus, delays)
    batch = run_batch(tasks, run_hil_task, _task_died, worker_count(cfg.workers, len(tasks)),
                      progress=progress)   # the commands' interruption rule
    got = {row["index"]: row for row in batch.rows}
    if batch.stopped_by is not None:
        done = [got[t.index] for t in tasks if t.index in got]
        if out is not None:
            mark = (f"# interrupted by {batch.stopped_by}: {len(done)} of {len(tasks)} runs finished; not done: "
                    f"runs {ranges(t.index for t in batch.not_done)}\n")
            out.write("hil.csv", lambda p: p.write_text(mark + rows_csv(done)))
            out.commit()
        raise Interrupted(batch.stopped_by, 0.0, len(done))
    rows = [got[t.index] for t in tasks]
    mark_lost(rows)
    measured = {(c.name.lower(), n): measured_failing_delay(rows, c.name.lower(), n)
                for c in cfg.cases for n in cfg.noise}
    res = HilResult(cfg, rows, tuple(delays), predicted, measured)
    res.wall_time = time.perf_counter() - t0
    if out is not None:
        out.write("hil.csv", lambda p: p.write_text(rows_csv(rows)))
        out.write("margins.csv", lambda p: p.write_text(margins_csv(res)))
        figures(res, out.staging_folder())
        res.wall_time = time.perf_counter() - t0
        out.write("report.md", lambda p: p.write_text(report(res)))
        res.files = out.commit()
    return res


# --------------------------------------------------------------------------------------------
# Command line: auv-cosim hil-study --out DIR [--full] [--duration S] [--workers N]
# --------------------------------------------------------------------------------------------

def add_hil_arguments(parser) -> None:
    parser.add_argument("--out", default="hil-study", metavar="DIR",
                        help="write hil.csv, margins.csv, the figures and report.md here (default: ./hil-study)")
    parser.add_argument("--full", action="store_true",
                        help="the full grid: 400 s missions, delays 0..10, five jitter probabilities and drop rates")
    parser.add_argument("--duration", type=limits.duration, metavar="S",
                        help="mission length (default 200 s; --full 400 s)")
    parser.add_argument("--workers", type=limits.workers, default=None, help="worker processes (default: CPU count)")
    parser.add_argument("--fmu-dir", metavar="DIR", help="where the five FMUs are built (default as for build-fmus)")
    limits.add_step_timeout(parser)


def hil_command(args) -> int:
    """``auv-cosim hil-study``: 0 when every run ran (a diverged run is a finding), 1 if some failed, 2 on
    bad input, 128 + the signal when interrupted (then only the partial hil.csv is published)."""
    import signal
    import sys

    extra = {"workers": args.workers, "step_timeout": args.step_timeout}
    if args.duration is not None:
        extra["duration"] = args.duration
    cfg = HilConfig.full(**extra) if args.full else HilConfig(**extra)
    try:
        res = hil_study(cfg, args.out, args.fmu_dir)
    except Interrupted as exc:
        print(f"auv-cosim hil-study: interrupted by {exc.signal}: {exc.steps} runs finished, written (marked "
              f"interrupted) into {args.out}/hil.csv; no figures, margins or report", file=sys.stderr)
        return 128 + int(getattr(signal, exc.signal, signal.SIGINT))
    print(f"{len(res.rows)} runs in {res.wall_time:.1f} s -> {args.out}/ (hil.csv, margins.csv, fig_delay.png, "
          "fig_jitter_drop.png, report.md)")
    print(f"{'law':<15}{'lost at (no noise)':>20}{'lost at (noise)':>17}{'predicted':>11}{'yaw DM':>9}{'surge DM':>10}")
    for case, p in res.predicted.items():
        meas = [_fmt_delay(res.measured.get((case.name.lower(), n))) if n in cfg.noise else "-" for n in (False, True)]
        print(f"{case.label:<15}{meas[0]:>20}{meas[1]:>17}{p['all']:>11}{p['yaw'].delay_steps:>9.2f}"
              f"{p['surge'].delay_steps:>10.2f}")
    for r in res.failed:
        print(f"{r['case']} noise={r['noise']} {r['kind']}: {r['status']}: {r['error']}", file=sys.stderr)
    return 0 if not res.failed else 1
