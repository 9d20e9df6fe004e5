"""The paper reproduction through the co-simulation: ``auv-cosim reproduce [--out DIR]``.

Every table and figure comes from missions run through the five FMUs by the master (Gauss-Seidel,
2 Hz), spread over a process pool. The drift-rate analysis (claim 3) uses the in-process loop
from :mod:`.drift`, which is bit-identical to the co-simulation (tested), because it needs many
seeds and long horizons.
"""
from __future__ import annotations

import concurrent.futures as cf
import csv
import io
import json
import math
import os
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from auvcosim.models import controllers as ctl
from auvcosim.models import sensors as sn
from auvcosim.models.indices import INDEX_NAMES, INDEX_UNITS
from auvcosim.models.kinematics import wrap_angle
from auvcosim.models.params import PAPER, PARAMETER_SET_NAMES, THETA_NAMES, parameter_set
from auvcosim.orchestrator.auv.auv_system import auv_system, ensure_fmus, run_cosim
from auvcosim.orchestrator.auv.layout import mission_indices
from auvcosim.orchestrator.auv.mission import ControllerCase, Mission6Config, MissionConfig
from auvcosim.orchestrator.auv.plots import plot_against, pyplot  # the project's one matplotlib set-up (Agg)
from auvcosim.orchestrator.cosim import limits
from auvcosim.orchestrator.cosim.errors import ConfigurationError, DivergenceError
from auvcosim.orchestrator.cosim.interrupt import STOP
from auvcosim.orchestrator.cosim.master import Component, Connection, CoSimulation, Experiment, System
from auvcosim.orchestrator.cosim.pool import run_batch

from . import drift

#: The paper's Tables 1-2, rows J_uv, J_r, J_psi, J_tau; columns in CASES order (the scan scrambles the row
#: labels: docs/paper-notes.md, "Tables 1 and 2").
PAPER_TABLE1 = {
    "J_uv": (0.0011, 3.9892e-8, 0.0011, 6.5414e-6),
    "J_r": (0.0003, 9.5260e-6, 0.0003, 1.3727e-5),
    "J_psi": (0.1249, 0.0009, 0.1021, 0.0015),
    "J_tau": (3.9795, 4.5612, 3.9753, 4.5633),
}
PAPER_TABLE2 = {
    "J_uv": (None, 0.0070, 0.0067, 0.0048),
    "J_r": (None, 0.0278, 0.0212, 0.0189),
    "J_psi": (None, 2.1421, 2.4389, 2.4539),
    "J_tau": (None, 8.9384, 8.9091, 8.9012),
}
CASES = (ControllerCase.ASB_ADAPTIVE, ControllerCase.ASB_PERFECT, ControllerCase.DCAL_ADAPTIVE,
         ControllerCase.DCAL_PERFECT)
COLUMNS = ("ASB adaptive", "ASB perfect", "DCAL adaptive", "DCAL perfect")
ROWS = INDEX_NAMES                       # the table rows are the indices of models/indices.py
UNITS = dict(zip(INDEX_NAMES, INDEX_UNITS))


@dataclass(frozen=True)
class Job:
    """One co-simulation run: a label, the mission (a 3-DOF ``MissionConfig`` or a ``Mission6Config``, run
    through its own FMUs), divergence bounds ((inst, var, bound), ...).

    ``parameter_set``, ``kind`` (``t1``, ``t2``, ``t1deg``, ``t2deg``, ``mc``, ``long``, ``t1mod``,
    ``t2mod``, ``obsloop``) and ``variant`` say what the job is; the label is made from them
    (:meth:`of`) and is only the job's key in the results. ``keep_signals``: whether its result carries
    the recorded signals (True: all; a tuple: those named) or only status and indices (False). The
    signals of a 400 s run are ~0.2 MB, of a 2000 s run ~1.3 MB, for the worker to send and this process
    to read while it draws figures -- a worker waited up to 0.3-1.5 s in sending one."""

    label: str
    mission: MissionConfig | Mission6Config
    bounds: tuple = ()          # ((instance, variable, bound), ...)
    parameter_set: str = "paper"
    kind: str = ""
    variant: tuple = ()
    keep_signals: bool | tuple = True
    step_timeout: float | None = None   # s: the run watched (a hung FMU costs only this job)

    @classmethod
    def of(cls, parameter_set: str, kind: str, variant: tuple, mission, bounds: tuple = ()) -> "Job":
        label = "/".join((parameter_set, kind) + tuple(str(v) for v in variant))
        return cls(label, mission, bounds, parameter_set, kind, tuple(variant))


@dataclass
class JobResult:
    label: str
    status: str
    indices: dict
    signals: dict
    error: str = ""
    wall_time: float = 0.0
    stop: tuple = ()             # a divergence: (instance, variable, bound or None), read from the error
    parameter_set: str = "paper"


def _run_job(job: Job, fmus: dict) -> JobResult:
    res, raw = run_cosim(job.mission, fmus, bounds={(i, v): b for i, v, b in job.bounds},   # either DOF set
                         step_timeout=job.step_timeout)
    err = raw.error
    stop = (err.instance, err.variable, err.bound) if isinstance(err, DivergenceError) else ()
    keep = job.keep_signals
    signals = res.signals if keep is True else {k: v for k, v in res.signals.items() if keep and k in keep}
    return JobResult(job.label, raw.status, res.indices, signals, str(err or ""), raw.wall_time, stop,
                     job.parameter_set)


def _kept(values) -> bool | tuple:
    """The signals a run shared by jobs keeps: everything any of them keeps."""
    if any(v is True for v in values):
        return True
    names = sorted({k for v in values if v for k in v})
    return tuple(names) if names else False


def _run_job_task(task) -> JobResult:
    """A pool task (job, {FMU name: path}); never raises: a failure is the job's result."""
    job, fmus = task
    try:
        return _run_job(job, fmus)
    except Exception as exc:  # noqa: BLE001 -- reported as the job's result, the other jobs go on
        return JobResult(job.label, "error", {}, {}, f"{type(exc).__name__}: {exc}", parameter_set=job.parameter_set)


def _job_died(task, proc) -> JobResult:
    return JobResult(task[0].label, "worker-died", {}, {},
                     f"the worker process died while running this job (exit code {proc.exitcode})",
                     parameter_set=task[0].parameter_set)


def schedule(jobs) -> list[list[Job]]:
    """The runs that ``jobs`` need, in the order the pool takes them: one group per distinct run (jobs
    with an equal mission and bounds -- e.g. Table 2's runs and the Monte Carlo's seed 0 -- are one
    run), longest mission first so no long run starts at the end while the other worker idles; among
    equal lengths, ``jobs``' order."""
    groups: dict = {}
    for job in jobs:
        groups.setdefault((job.mission, job.bounds), []).append(job)
    return sorted(groups.values(), key=lambda g: -g[0].mission.duration)


def run_jobs(jobs, fmu_dir, workers: int | None = None, progress=None, on_result=None) -> dict:
    """Run ``jobs`` through the FMUs; returns {label: JobResult} in ``jobs``' order (the signals identical
    to a serial run's: every job is deterministic given its mission, so jobs with an equal mission and
    bounds share one run, see :func:`schedule`; the indices, numpy sums over them, may differ in the last
    bit between processes -- measured on 6-DOF runs, ~1e-16 relative). With more than one worker they run on the core's process pool
    (``cosim.pool.run_pool``: each worker extracts the FMUs once, a worker that dies is replaced and only
    the job it was running is reported, as ``worker-died``). ``on_result(JobResult)`` is called for each
    job as its run completes (from the thread that called run_jobs).

    Under the interruption rule (:func:`.cosim.pool.run_batch`): after a signal the jobs not done are
    missing from the returned dict (the caller compares with ``jobs``)."""

    runs = schedule(jobs)
    workers = workers or min(len(runs), os.cpu_count() or 1)
    # built (if needed) here, once: workers only load them -- a worker must never rebuild FMUs that
    # other processes are running
    fmus = {name: str(path) for name, path in ensure_fmus(fmu_dir).items()}
    out = {}
    group_of = {g[0].label: g for g in runs}

    def on_run(res: JobResult) -> None:
        for job in group_of[res.label]:
            one = res if job.label == res.label else replace(res, label=job.label)
            out[job.label] = one
            if on_result:
                on_result(one)
        if progress:
            progress(len(out), len(jobs))

    tasks = [(replace(g[0], keep_signals=_kept([j.keep_signals for j in g])), fmus) for g in runs]
    run_batch(tasks, _run_job_task, _job_died, workers, on_run)
    return {job.label: out[job.label] for job in jobs if job.label in out}


# --------------------------------------------------------------------------------------------
# The scenario (docs/calibration.md gives the measurements behind every choice)
# --------------------------------------------------------------------------------------------

#: Zig-zag with four 45 deg turns (they excite theta3, theta6) and straight legs (where drift shows).
WAYPOINTS = ((0.0, 0.0), (100.0, 0.0), (150.0, 50.0), (250.0, 50.0), (300.0, 0.0), (400.0, 0.0))
#: theta order: m-Xud, m-Yvd, Iz-Nrd, -Xuu, -Yv, -Nr, -Yr, -Nv. "Yaw in degrees" hypothesis: the yaw
#: parameters theta3, theta6 adapted with Gamma = 100 in degree units, i.e. 100 (180/pi)^2 in SI.
GAMMA_DEG = (100.0, 100.0, 100.0 * (180.0 / math.pi) ** 2, 100.0, 100.0, 100.0 * (180.0 / math.pi) ** 2, 100.0, 100.0)
#: "par. drift": theta^3 leaves [0, DRIFT_FACTOR * theta3] (a divergence bound of the master). Only theta^3:
#: under ASB with degree-unit yaw gains theta^6 rises to ~3.2 theta6 with and without noise (adaptation
#: on the turns, not noise-driven), while theta^3 reaches 2.8 theta3 with noise and 0.83 theta3 without.
DRIFT_FACTOR = 2.0


def paper_scenario(parameter_set: str = "paper", **changes) -> MissionConfig:
    """The reproduction's mission (choices the paper does not state; see docs/calibration.md).

    u_c = 1.5 m/s and v_c = 0.33 m/s: the commanded sway gives the Munk moment and sway damping that
    put J_tau at the paper's level (about 4e6); DCAL stays stable (2 m/s surge alone can destabilise
    it: docs/paper-notes.md, "What is not reproduced"). rho0 = 30 m: the smallest radius that does
    not make the crabbing vehicle circle a way-point. Start on the cruise condition (no start-up
    transient: the paper's ASB perfect J_uv = 4e-8 rules one out). Adaptive cases start from
    theta^(0) = 0.8 theta (a 20 % prior error).
    """
    base = MissionConfig(parameter_set=parameter_set, waypoints=WAYPOINTS, u_c=1.5, v_c=0.33, rho0=30.0,
                         initial_state=(0.0, 0.0, 0.0, 1.5, 0.33, 0.0), theta0_factor=0.8)
    return replace(base, **changes)


#: The (instance, variable) whose bound marks "par. drift".
DRIFT_VARIABLE = ("controller", "theta_hat[3]")


def _drift_bounds(mission: MissionConfig) -> tuple:
    th = mission.vehicle().theta
    return ((*DRIFT_VARIABLE, DRIFT_FACTOR * th[2]),)


def _case(mission: MissionConfig, case: ControllerCase, gamma=None) -> MissionConfig:
    m = mission.with_case(case)
    if gamma is not None:
        m = replace(m, controller=replace(m.controller, Gamma=gamma))
    return m


#: most noise seeds of the Monte Carlo table (each is four 400 s co-simulations per parameter set)
MAX_SEEDS = limits.MAX_SEEDS


@dataclass(frozen=True)
class ReproduceConfig:
    parameter_sets: tuple = PARAMETER_SET_NAMES
    seeds: int = 20                 # Monte Carlo seeds for Table 2's confidence intervals
    workers: int | None = None      # process pool size (default: CPU count)
    long_horizon: float = 2000.0    # the drift / modification runs
    duration: float | None = None   # cap every mission (smoke tests); None: the paper's 400 s
    drift_seeds: int = 8            # seeds of the in-process drift-rate measurement
    step_timeout: float | None = None   # s: every co-simulation watched (--step-timeout)

    def __post_init__(self):
        check_study_config(self, "reproduction")


def check_study_config(cfg, owner: str) -> None:
    """The checks both studies' configurations share: ``seeds`` in [2, MAX_SEEDS], ``drift_seeds`` in
    [1, MAX_SEEDS], ``workers`` unset or >= 1; every problem at once (:class:`ConfigurationError`)."""
    problems = []
    for name, lo in (("seeds", 2), ("drift_seeds", 1)):
        v = getattr(cfg, name)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= MAX_SEEDS:
            problems.append(f"{name} = {v!r} must be an integer in [{lo}, {MAX_SEEDS}]")
    if cfg.workers is not None and (isinstance(cfg.workers, bool) or not isinstance(cfg.workers, int)
                                    or cfg.workers < 1):
        problems.append(f"workers = {cfg.workers!r} must be an integer >= 1 (or unset: the CPU count)")
    if problems:
        raise ConfigurationError(problems, owner)


def build_jobs(cfg: ReproduceConfig) -> list[Job]:
    jobs = []
    noise = sn.PAPER_NOISE
    for ps in cfg.parameter_sets:
        base = paper_scenario(ps)
        for case in CASES:
            tag = case.name.lower()
            jobs.append(Job.of(ps, "t1", (tag,), _case(base, case), _drift_bounds(base)))
            jobs.append(Job.of(ps, "t2", (tag,), _case(replace(base, sensors=noise), case), _drift_bounds(base)))
            jobs.append(Job.of(ps, "t1deg", (tag,), _case(base, case, GAMMA_DEG), _drift_bounds(base)))
            jobs.append(Job.of(ps, "t2deg", (tag,), _case(replace(base, sensors=noise), case, GAMMA_DEG),
                            _drift_bounds(base)))
    base = paper_scenario("paper")
    for seed in range(cfg.seeds):
        for case in CASES:
            jobs.append(Job.of("paper", "mc", (case.name.lower(), seed),
                            _case(replace(base, sensors=replace(noise, seed=seed)), case), _drift_bounds(base)))
    long = replace(base, sensors=noise, duration=cfg.long_horizon)
    th0 = tuple(0.8 * base.vehicle().theta)
    for mod, gain in (("none", 0.0), ("sigma", 1e-6), ("e1", 1e-4)):
        for law in ("asb", "dcal"):
            ctrl = ctl.ControllerConfig(law=law, Gamma=GAMMA_DEG, modification=mod, mod_gain=gain,
                                        theta_bar=th0 if mod != "none" else None)
            jobs.append(Job.of("paper", "long", (law, mod), replace(long, controller=ctrl)))
    for mod, gain in (("sigma", 1e-6), ("e1", 1e-4)):
        ctrl = ctl.ControllerConfig(law="asb", Gamma=GAMMA_DEG, modification=mod, mod_gain=gain, theta_bar=th0)
        jobs.append(Job.of("paper", "t1mod", (mod,), replace(base, controller=ctrl)))
        jobs.append(Job.of("paper", "t2mod", (mod,), replace(base, controller=ctrl, sensors=noise)))
    pos_noise = replace(noise, bound_x=1.0, bound_y=1.0)
    for case in (ControllerCase.DCAL_ADAPTIVE, ControllerCase.DCAL_PERFECT):
        for kind in ("nonlinear", "kalman"):
            jobs.append(Job.of("paper", "obsloop", (kind, case.name.lower()),
                            _case(replace(base, sensors=pos_noise, observer=kind, use_observer=True), case)))
        jobs.append(Job.of("paper", "obsloop", ("measured", case.name.lower()),
                               _case(replace(base, sensors=pos_noise), case)))
    if cfg.duration is not None:
        jobs = [replace(j, mission=replace(j.mission, duration=min(j.mission.duration, cfg.duration))) for j in jobs]
    if cfg.step_timeout is not None:
        jobs = [replace(j, step_timeout=cfg.step_timeout) for j in jobs]
    # the signals are read by the figures, the measured-state Table 2 and the final theta^ of the extra runs
    # (of the long runs only t, theta^3 and theta^6: fig_modifications and the final values)
    return [replace(j, keep_signals=LONG_SIGNALS if j.kind == "long" else
                    (j.label in FIGURE_RUNS or (j.parameter_set == "paper" and j.kind in ("t2", "obsloop"))))
            for j in jobs]


#: the signals of the long runs that are read
LONG_SIGNALS = ("t", "theta_hat3", "theta_hat6")


# --------------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------------

def _is_drift(res: JobResult) -> bool:
    """Stopped by the "par. drift" bound on theta^3 (not by another divergence, e.g. a NaN)."""
    return res.status == "diverged" and res.stop[:2] == DRIFT_VARIABLE and res.stop[2] is not None


def _status_cell(res: JobResult) -> str:
    return "drift" if _is_drift(res) else ("diverged" if res.status == "diverged" else res.status)


def _cell(res: JobResult, row: str) -> str:
    if res.status != "ok":
        return _status_cell(res)
    return f"{res.indices[row]:.6g}"


def table(results: dict, prefix: str) -> dict:
    """{row: [cell per column]} for the four cases of ``prefix`` (e.g. 'paper/t1')."""
    return {row: [_cell(results[f"{prefix}/{case.name.lower()}"], row) for case in CASES] for row in ROWS}


def measured_table(results: dict, prefix: str) -> dict:
    """Like :func:`table` but with the indices computed on the measured states (u_m, v_m, r_m, psi_m)."""

    out = {row: [] for row in ROWS}
    for case in CASES:
        res = results[f"{prefix}/{case.name.lower()}"]
        if res.status != "ok" or not res.signals:
            for row in ROWS:
                out[row].append(_status_cell(res))
            continue
        J = mission_indices(res.signals, measured=True)
        for row in ROWS:
            out[row].append(f"{J[row]:.6g}")
    return out


def write_table_csv(tab: dict, path: Path) -> None:
    """CSV of a table {row: [cell per case]}: a header ``index,<COLUMNS>``, then a line a row."""
    lines = ["index," + ",".join(COLUMNS)] + [f"{row}," + ",".join(cells) for row, cells in tab.items()]
    path.write_text("\n".join(lines) + "\n")


def _fmt(x) -> str:
    return "—" if x is None else (f"{x:.4g}" if isinstance(x, float) else str(x))


def markdown_table(tab: dict, paper: dict | None, units: dict | None = None) -> str:
    """Markdown of a table {row: [cell per case]}; with ``paper`` ({row: paper value per case}) each cell
    is ours / the paper's = ratio. A row is labelled with its unit when ``units`` (default: the 3-DOF
    indices' :data:`UNITS`) has one."""
    units = UNITS if units is None else units
    head = "| index | " + " | ".join(COLUMNS) + " |\n|---|" + "---|" * len(COLUMNS) + "\n"
    lines = []
    for row, ours_row in tab.items():
        cells = []
        for j, ours in enumerate(ours_row):
            ref = paper[row][j] if paper else None
            if paper is None:
                cells.append(ours)
            elif ref is None:
                cells.append(f"{ours} (paper: par. drift)")
            elif ours in ("drift",) or not _is_num(ours):
                cells.append(f"{ours} (paper {_fmt(ref)})")
            else:
                cells.append(f"{float(ours):.4g} / {_fmt(ref)} = ×{float(ours) / ref:.3g}")
        label = f"{row} [{units[row]}]" if row in units else row
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return head + "\n".join(lines) + "\n"


def _is_num(s) -> bool:
    try:
        float(s)
        return True
    except (TypeError, ValueError):
        return False


def monte_carlo_table(results: dict, seeds: int, prefix: str = "paper/mc", rows=ROWS,
                      is_drift=None) -> tuple[dict, dict]:
    """Mean and 95 % confidence half-width (Student t) of each index over the seeds (the runs
    ``{prefix}/{case}/{seed}``); drifted runs (``is_drift(result)``, default: stopped by the 3-DOF study's
    "par. drift" bound) are counted and excluded, as are failed ones."""
    from scipy.stats import t as student

    is_drift = is_drift or _is_drift
    mean, half = {}, {}
    for row in rows:
        mean[row], half[row] = [], []
        for case in CASES:
            vals = [results[f"{prefix}/{case.name.lower()}/{s}"] for s in range(seeds)]
            ok = np.array([r.indices[row] for r in vals if r.status == "ok"])
            n_drift = sum(is_drift(r) for r in vals)
            n_other = sum(r.status != "ok" and not is_drift(r) for r in vals)
            note = ", ".join(x for x in (f"{n_drift} drift" if n_drift else "", f"{n_other} failed" if n_other else "") if x)
            if len(ok) >= 2:
                hw = student.ppf(0.975, len(ok) - 1) * ok.std(ddof=1) / math.sqrt(len(ok))
                mean[row].append(f"{ok.mean():.4g} ± {hw:.2g}" + (f" ({note})" if note else ""))
            else:
                mean[row].append(f"{note} of {seeds}")
            half[row].append(len(ok))
    return mean, half


# --------------------------------------------------------------------------------------------
# Observer study (section 3.4, Fig. 2) through the FMUs: the guidance is swapped for the
# heading-profile reference FMU, psi(t) = 0.5 sin(0.03 t), +-1 m position noise.
# --------------------------------------------------------------------------------------------

def observer_system(fmus: dict, method: str, duration: float = 400.0, seed: int = 0):
    mission = replace(MissionConfig(duration=duration, initial_state=(0.0, 0.0, 0.0, 1.0, 0.0, 0.0), u_c=1.0,
                                    sensors=replace(sn.SensorConfig.observer_study(), seed=seed), observer=method),
                      controller=ctl.ControllerConfig(law="dcal", adaptive=False))
    base = auv_system(mission, fmus)
    comps = tuple(Component("reference", str(fmus["reference"]), {"amplitude": 0.5, "omega": 0.03, "u_c": 1.0})
                  if c.name == "guidance" else c for c in base.components)
    conns = tuple(Connection(("reference", c.start[1]), c.end) if c.start[0] == "guidance" else c
                  for c in base.connections if c.end[0] != "guidance")
    order = tuple("reference" if n == "guidance" else n for n in base.order)
    record = tuple((i, v) for i, v in (("plant", "x"), ("plant", "y"), ("plant", "psi"), ("plant", "u"), ("plant", "v"),
                                       ("sensors", "x_m"), ("sensors", "y_m"), ("observer", "u_hat"),
                                       ("observer", "v_hat"), ("observer", "x_hat"), ("observer", "y_hat"),
                                       ("reference", "psi_d")))
    return System(comps, conns, order), Experiment(stop_time=duration, record=record)


def observer_study(fmus: dict, settle: float = 50.0, duration: float = 400.0) -> dict:
    """RMS body-velocity error of the nonlinear observer, the Kalman variant and of differencing the
    noisy positions, after ``settle`` seconds."""

    out = {}
    for method in ("nonlinear", "kalman"):
        system, exp = observer_system(fmus, method, duration)
        settle = min(settle, duration / 4)
        res = CoSimulation(system).run(exp)
        if res.status != "ok":
            raise RuntimeError(f"observer study ({method}) failed: {res.error}")
        sig = res.as_dict()
        k0 = int(settle / exp.step_size)
        eu = sig["observer.u_hat"] - sig["plant.u"]
        ev = sig["observer.v_hat"] - sig["plant.v"]
        out[method] = {"signals": sig, "settle": settle, "rms_u": float(np.sqrt(np.mean(eu[k0:] ** 2))),
                       "rms_v": float(np.sqrt(np.mean(ev[k0:] ** 2))),
                       "rms_pos": float(np.sqrt(np.mean((sig["observer.x_hat"] - sig["plant.x"])[k0:] ** 2
                                                        + (sig["observer.y_hat"] - sig["plant.y"])[k0:] ** 2)))}
    sig = out["nonlinear"]["signals"]
    h = float(sig["time"][1] - sig["time"][0])
    dx, dy = np.diff(sig["sensors.x_m"]) / h, np.diff(sig["sensors.y_m"]) / h
    psi = sig["plant.psi"][1:]
    ud = np.cos(psi) * dx + np.sin(psi) * dy          # earth-frame difference rotated into the body
    vd = -np.sin(psi) * dx + np.cos(psi) * dy
    k0 = int(settle / h)
    out["differencing"] = {"settle": settle, "rms_u": float(np.sqrt(np.mean((ud - sig["plant.u"][1:])[k0:] ** 2))),
                           "rms_v": float(np.sqrt(np.mean((vd - sig["plant.v"][1:])[k0:] ** 2)))}
    return out


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------

_DEG = 180.0 / math.pi


def _save(plt, fig, path: Path, title: str | None = None, legends=()) -> None:
    """A grid and a legend on each axes of ``legends``, ``title`` over the figure, the PNG written to ``path``
    (100 dpi) and the figure closed: how every figure of the study ends."""
    for a in legends:
        a.grid(alpha=0.3)
        a.legend(fontsize=7)
    if title is not None:
        fig.suptitle(title)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)


def fig2(obs: dict, path: Path) -> None:
    plt = pyplot()
    sig = obs["nonlinear"]["signals"]
    t = sig["time"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    ax[0, 0].plot(t, sig["plant.x"] - sig["observer.x_hat"], label="x - x^")
    ax[0, 0].plot(t, sig["plant.y"] - sig["observer.y_hat"], label="y - y^")
    ax[0, 0].plot(t, sig["plant.x"] - sig["sensors.x_m"], ",", color="grey", label="x - x_m (noise)")
    ax[0, 0].set_ylabel("position error [m]")
    ax[0, 1].plot(t, sig["plant.u"] - sig["observer.u_hat"], label="u - u^ (nonlinear)")
    ax[0, 1].plot(t, sig["plant.v"] - sig["observer.v_hat"], label="v - v^ (nonlinear)")
    k = obs["kalman"]["signals"]
    ax[0, 1].plot(t, k["plant.u"] - k["observer.u_hat"], "--", label="u - u^ (Kalman)")
    ax[0, 1].set_ylabel("velocity error [m/s]")
    ax[1, 0].plot(sig["plant.y"], sig["plant.x"], label="true")
    ax[1, 0].plot(sig["observer.y_hat"], sig["observer.x_hat"], "--", label="estimate")
    ax[1, 0].set_xlabel("y [m]")
    ax[1, 0].set_ylabel("x [m]")
    plot_against(ax[1, 1], t, sig["plant.u"], sig["observer.u_hat"], ("u", "u^"))
    plot_against(ax[1, 1], t, sig["plant.v"], sig["observer.v_hat"], ("v", "v^"))
    ax[1, 1].set_ylabel("velocity [m/s]")
    ax[1, 1].set_xlabel("t [s]")
    _save(plt, fig, path, "Fig. 2: nonlinear observer, K10 = 0.001 I, K20 = I, 2 Hz, ±1 m position noise, "
          "psi = 0.5 sin 0.03t", ax.flat)


def fig_theta(results: dict, labels: dict, path: Path, title: str, mark=(3, 6)) -> None:
    """theta^_i / theta_i for the given runs {legend: label}."""
    plt = pyplot()
    fig, axs = plt.subplots(2, 4, figsize=(13, 5.5), sharex=True)

    for name, label in labels.items():
        res = results[label]
        if not res.signals:
            continue   # the run failed: it is listed under "Runs that failed"
        th = parameter_set(res.parameter_set).theta
        t = res.signals["t"]
        for i, a in enumerate(axs.flat):
            a.plot(t, res.signals[f"theta_hat{i + 1}"] / th[i], label=name)
    for i, a in enumerate(axs.flat):
        a.set_title(f"theta{i + 1} = {THETA_NAMES[i]}", fontsize=9, color="red" if (i + 1) in mark else "black")
        a.grid(alpha=0.3)
        a.axhline(1.0, color="k", lw=0.5)
    axs[0, 0].legend(fontsize=7)
    axs[0, 0].set_ylabel("theta^ / theta")
    axs[1, 0].set_ylabel("theta^ / theta")
    _save(plt, fig, path, title)


def fig6(results: dict, path: Path) -> None:
    plt = pyplot()
    a, d = results["paper/t1/asb_adaptive"].signals, results["paper/t1/dcal_adaptive"].signals
    t = a["t"]
    fig, ax = plt.subplots(2, 3, figsize=(13, 6), sharex=True)
    ax[0, 0].plot(t, a["psi_d"] * _DEG)
    ax[0, 0].set_ylabel("psi_d [deg]")
    ax[0, 1].plot(t, a["r_d"] * _DEG)
    ax[0, 1].set_ylabel("r_d [deg/s]")
    ax[0, 2].plot(t, a["u_d"], label="u_d")
    ax[0, 2].plot(t, a["v_d"], label="v_d")
    ax[0, 2].set_ylabel("[m/s]")
    ax[0, 2].legend(fontsize=7)
    for sig, name in ((a, "ASB"), (d, "DCAL")):
        ax[1, 0].plot(t, wrap_angle(sig["psi"] - sig["psi_d"]) * _DEG, label=name)
        ax[1, 1].plot(t, (sig["r"] - sig["r_d"]) * _DEG, label=name)
        ax[1, 2].plot(t, np.hypot(sig["u"] - sig["u_d"], sig["v"] - sig["v_d"]), label=name)
    ax[1, 0].set_ylabel("psi - psi_d [deg]")
    ax[1, 1].set_ylabel("r - r_d [deg/s]")
    ax[1, 2].set_ylabel("|(u, v) - (u_d, v_d)| [m/s]")
    for x in ax.flat:
        x.grid(alpha=0.3)
    for x in ax[1]:
        x.legend(fontsize=7)
        x.set_xlabel("t [s]")
    _save(plt, fig, path, "Fig. 6: desired states (top) and tracking errors of adaptive ASB and DCAL, no noise")


def fig8(results: dict, path: Path) -> None:
    plt = pyplot()
    s = results["paper/t2/dcal_adaptive"].signals
    t = s["t"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for a, (act, des, scale, unit) in zip(ax.flat, (("psi", "psi_d", _DEG, "deg"), ("r", "r_d", _DEG, "deg/s"),
                                                    ("u", "u_d", 1.0, "m/s"), ("v", "v_d", 1.0, "m/s"))):
        val = np.unwrap(s[act]) if act == "psi" else s[act]
        plot_against(a, t, val * scale, s[des] * scale, (act, des))
        if act != "psi":
            a.plot(t, s[act + "_m"] * scale, ",", color="grey", label=act + "_m")
        a.set_ylabel(f"{act} [{unit}]")
    _save(plt, fig, path, "Fig. 8: DCAL adaptive with noise (51)-(54): actual (solid) and desired (dashed) states",
          ax.flat)


def fig_path(results: dict, path: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(9, 4))
    wp = np.array(WAYPOINTS)
    ax.plot(wp[:, 1], wp[:, 0], "o--", color="grey", label="way-points")
    for label, name in (("paper/t1/asb_adaptive", "ASB adaptive"), ("paper/t1/dcal_perfect", "DCAL perfect"),
                        ("paper/t2/dcal_adaptive", "DCAL adaptive, noise")):
        s = results[label].signals
        ax.plot(s["y"], s["x"], label=name)
    ax.set_xlabel("y east [m]")
    ax.set_ylabel("x north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("Vehicle path over the way-points")
    _save(plt, fig, path, None, [ax])


def fig_modifications(results: dict, path: Path) -> None:
    plt = pyplot()

    fig, ax = plt.subplots(1, 2, figsize=(11, 4), sharex=True)
    for mod in ("none", "sigma", "e1"):
        for law, style in (("asb", "-"), ("dcal", "--")):
            s = results[f"paper/long/{law}/{mod}"].signals
            ax[0].plot(s["t"], s["theta_hat3"] / PAPER.theta[2], style, label=f"{law.upper()} {mod}")
            ax[1].plot(s["t"], s["theta_hat6"] / PAPER.theta[5], style, label=f"{law.upper()} {mod}")
    ax[0].set_ylabel("theta^3 / theta3")
    ax[1].set_ylabel("theta^6 / theta6")
    for a in ax:
        a.set_xlabel("t [s]")
    _save(plt, fig, path, "Drift with noise, yaw gains in degree units: none vs sigma- and e1-modification", ax)


# --------------------------------------------------------------------------------------------
# Drift-rate analysis (claim 3), in-process (bit-identical to the co-simulation)
# --------------------------------------------------------------------------------------------

def drift_analysis(seeds: int = 8, duration: float | None = None) -> list[dict]:
    """Predicted (from (48) and the noise law) versus measured mean rates of theta^3, theta^6 on a
    straight cruise, for several noise levels and Gamma; DCAL's expected rate is zero."""

    b = drift.NoiseBounds()
    yaw_only = drift.NoiseBounds(psi=b.psi, u=0.0, v=0.0, r=b.r)
    yaw_x3 = drift.NoiseBounds(psi=3 * b.psi, u=0.0, v=0.0, r=3 * b.r)
    rows = []
    for law, gamma, bounds, label in (
            ("asb", 100.0, yaw_only, "psi, r noise (50), (53); Gamma = 100"),
            ("asb", 100.0, yaw_x3, "psi, r noise x3; Gamma = 100"),
            ("asb", 100.0, b, "all four channels (50)-(53); Gamma = 100"),
            ("asb", GAMMA_DEG, yaw_only, "psi, r noise; yaw Gamma in degree units"),
            ("dcal", 100.0, b, "DCAL, all four channels; Gamma = 100"),
            ("dcal", GAMMA_DEG, yaw_only, "DCAL, psi, r noise; yaw Gamma in degree units")):
        cfg = ctl.ControllerConfig(law=law, Gamma=gamma)
        pred = drift.predicted_drift_rate(PAPER, cfg, bounds)
        mission = drift.cruise_mission(controller=cfg, bounds=bounds, duration=min(200.0, duration or 200.0))
        meas = drift.measure_drift_rate(mission, seeds=range(seeds), settle=min(40.0, mission.duration / 4))
        direct = drift.noise_product_rate(bounds, cfg)
        rows.append({"case": label, "law": law,
                     "theta3": {"direct": float(direct[2]), "predicted": float(pred.rate[2]),
                                "measured": float(meas.rate[2]), "se": float(meas.std_error[2])},
                     "theta6": {"direct": float(direct[5]), "predicted": float(pred.rate[5]),
                                "measured": float(meas.rate[5]), "se": float(meas.std_error[5])}})
    return rows


# --------------------------------------------------------------------------------------------
# The whole reproduction
# --------------------------------------------------------------------------------------------

def reproduce(out_dir, cfg: ReproduceConfig = ReproduceConfig(), fmu_dir=None, progress=None) -> dict:
    """Run everything, write DIR/table1.csv, table2.csv (+ per parameter set and variants), the
    figures, results.json and report.md. Returns the summary dict."""

    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmus = ensure_fmus(fmu_dir)
    fmu_dir = fmus["plant"].parent
    jobs = build_jobs(cfg)
    results: dict = {}
    arrived = threading.Condition()

    def collect(res: JobResult) -> None:
        with arrived:
            results[res.label] = res
            arrived.notify_all()

    with cf.ThreadPoolExecutor(max_workers=1) as side:
        # The two cores are shared: the pool's worker processes run the co-simulations (longest first),
        # and meanwhile this process runs the observer study (through the FMUs), the in-process drift
        # analysis and draws each figure as soon as the runs it shows are in -- nothing of it is left
        # for after the pool, when one core would idle.
        pending = side.submit(run_jobs, jobs, fmu_dir, cfg.workers, progress, collect)

        def ready(labels) -> dict:
            with arrived:
                arrived.wait_for(lambda: pending.done() or all(k in results for k in labels))
                return dict(results)

        def when_done(_) -> None:
            with arrived:
                arrived.notify_all()

        pending.add_done_callback(when_done)
        try:   # a signal stops the co-simulations here too (the flag); what they return is not a result
            obs = observer_study(fmus, duration=cfg.duration or 400.0)
            drift_rows = drift_analysis(cfg.drift_seeds, cfg.duration) if STOP.signal is None else []
            if STOP.signal is None:
                _figures(results, obs, out, ready)
        except Exception:  # noqa: BLE001 -- after a signal, a half-run study is the interruption, not a bug
            if STOP.signal is None:
                raise
        results = pending.result()
    if STOP.signal is not None:
        return write_interrupted(out, jobs, results, STOP.signal, time.perf_counter() - t0)
    summary = {"wall_time_s": None, "jobs": len(jobs), "tables": {}, "observer": {}, "drift": drift_rows,
               "long_horizon": cfg.long_horizon if cfg.duration is None else min(cfg.long_horizon, cfg.duration)}
    for ps in cfg.parameter_sets:
        for key in ("t1", "t2", "t1deg", "t2deg"):
            tab = table(results, f"{ps}/{key}")
            summary["tables"][f"{ps}/{key}"] = tab
            write_table_csv(tab, out / f"table{key[1]}{'_yaw_deg' if 'deg' in key else ''}_{ps}.csv")
    # the headline tables: paper parameter set, the paper's gains as printed
    write_table_csv(summary["tables"]["paper/t1"], out / "table1.csv")
    write_table_csv(summary["tables"]["paper/t2"], out / "table2.csv")
    summary["tables"]["paper/t2_measured"] = measured_table(results, "paper/t2")
    mc_mean, mc_n = monte_carlo_table(results, cfg.seeds)
    summary["tables"]["paper/mc"] = mc_mean
    for method in ("nonlinear", "kalman", "differencing"):
        summary["observer"][method] = {k: v for k, v in obs[method].items() if k != "signals"}
    for label in ("paper/t1mod/sigma", "paper/t1mod/e1", "paper/t2mod/sigma", "paper/t2mod/e1"):
        r = results[label]
        summary.setdefault("modifications", {})[label] = {"status": r.status, "indices": r.indices}
    for label in [j.label for j in jobs if j.kind in ("obsloop", "long")]:
        r = results[label]
        summary.setdefault("extra", {})[label] = {"status": r.status, "indices": r.indices, "error": r.error,
                                                   "theta3_final": float(r.signals["theta_hat3"][-1]) if r.signals else None,
                                                   "theta6_final": float(r.signals["theta_hat6"][-1]) if r.signals else None}
    failed = {k: r.error for k, r in results.items() if r.status not in ("ok", "diverged")}
    summary["failed_jobs"] = failed
    summary["wall_time_s"] = time.perf_counter() - t0
    (out / "results.json").write_text(json.dumps(summary, indent=2, default=float))
    (out / "report.md").write_text(render_report(summary, cfg, {j.label: j for j in jobs}))
    return summary


def write_interrupted(out: Path, jobs: list, results: dict, signal_name: str, wall: float,
                      index_names=INDEX_NAMES) -> dict:
    """An interrupted reproduction: ``interrupted.csv`` (one row per job: its status and indices, the jobs
    not done marked ``not done``) and ``interrupted.md`` (why, what is missing). The tables, figures and
    report of a complete reproduction are not written (they would mix finished and missing runs)."""
    not_done = [j.label for j in jobs if j.label not in results]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["job", "status", *index_names, "error"])
    for j in jobs:
        r = results.get(j.label)
        if r is None:
            w.writerow([j.label, "not done", *([""] * len(index_names)), f"interrupted by {signal_name}"])
        else:
            w.writerow([j.label, r.status, *[repr(r.indices[k]) if k in r.indices else "" for k in index_names],
                        r.error.splitlines()[0] if r.error else ""])
    (out / "interrupted.csv").write_text(buf.getvalue())
    (out / "interrupted.md").write_text(
        f"# Reproduction interrupted by {signal_name}\n\n{len(jobs) - len(not_done)} of {len(jobs)} co-simulations "
        f"finished in {wall:.1f} s; interrupted.csv has their status and indices. Tables, figures and the report "
        "are written by a complete run only.\n\nNot done:\n\n" + "".join(f"- {k}\n" for k in not_done))
    return {"interrupted": signal_name, "jobs": len(jobs), "not_done": not_done, "wall_time_s": wall,
            "files": ["interrupted.csv", "interrupted.md"]}


#: the runs the figures draw (their jobs keep their signals)
FIGURE_RUNS = frozenset({"paper/t1/asb_adaptive", "paper/t1/dcal_adaptive", "paper/t1/dcal_perfect",
                         "paper/t1deg/asb_adaptive", "paper/t1deg/dcal_adaptive", "paper/t2deg/asb_adaptive",
                         "paper/t2deg/dcal_adaptive", "paper/t2/dcal_adaptive"}
                        | {f"paper/long/{law}/{mod}" for mod in ("none", "sigma", "e1") for law in ("asb", "dcal")})


def _figures(results: dict, obs: dict, out: Path, ready=None) -> None:
    """All figures; one that needs a failed run is skipped (the failure is in the report).
    ``ready(labels)``, if given, is called before each figure and returns a copy of the results once
    the runs that figure shows are in (or will not come): the figures are drawn while the pool is still
    running the others."""
    t1, t1deg, t2, t2deg = "paper/t1/", "paper/t1deg/", "paper/t2/", "paper/t2deg/"
    long = tuple(f"paper/long/{law}/{mod}" for mod in ("none", "sigma", "e1") for law in ("asb", "dcal"))
    plan = (
        ((), lambda r: fig2(obs, out / "fig2_observer.png")),
        ((f"{t1}asb_adaptive", f"{t1}dcal_adaptive"), lambda r: fig_theta(
            r, {"ASB adaptive": f"{t1}asb_adaptive", "DCAL adaptive": f"{t1}dcal_adaptive"},
            out / "fig5_parameters_no_noise.png", "Fig. 5: parameter estimates, no noise (Gamma = 100 I, SI)")),
        ((f"{t1}asb_adaptive", f"{t1deg}asb_adaptive", f"{t1deg}dcal_adaptive"), lambda r: fig_theta(
            r, {"ASB, Gamma SI": f"{t1}asb_adaptive", "ASB, yaw Gamma in deg": f"{t1deg}asb_adaptive",
                "DCAL, yaw Gamma in deg": f"{t1deg}dcal_adaptive"},
            out / "fig5_parameters_no_noise_yaw_deg.png", "Fig. 5 (yaw gains in degree units): no noise")),
        ((f"{t1}asb_adaptive", f"{t1}dcal_adaptive"), lambda r: fig6(r, out / "fig6_tracking.png")),
        ((f"{t2deg}asb_adaptive", f"{t2deg}dcal_adaptive"), lambda r: fig_theta(
            r, {"ASB adaptive": f"{t2deg}asb_adaptive", "DCAL adaptive": f"{t2deg}dcal_adaptive"},
            out / "fig7_parameters_noise.png",
            "Fig. 7: parameter estimates with noise (51)-(54), yaw gains in degree units; theta3, theta6 in red")),
        ((f"{t2}dcal_adaptive",), lambda r: fig8(r, out / "fig8_dcal_noise.png")),
        ((f"{t1}asb_adaptive", f"{t1}dcal_perfect", f"{t2}dcal_adaptive"), lambda r: fig_path(r, out / "path.png")),
        (long, lambda r: fig_modifications(r, out / "drift_modifications.png")),
    )
    for labels, draw in plan:
        try:
            draw(results if ready is None else ready(labels))
        except KeyError:
            pass


def _agreement(s: dict, cfg: ReproduceConfig) -> list[str]:
    """The agreement section, written from the ratios in the tables."""
    out = []
    for key, paper, title in (("paper/t1", PAPER_TABLE1, "Table 1 (no noise)"), ("paper/t2", PAPER_TABLE2, "Table 2 (noise)")):
        tab = s["tables"][key]
        for j, col in ((1, "ASB perfect"), (3, "DCAL perfect"), (0, "ASB adaptive"), (2, "DCAL adaptive")):
            parts = []
            for row in ROWS:
                ours, ref = _num(tab[row][j]), paper[row][j]
                if ours is not None and ref:
                    parts.append(f"{row} ×{ours / ref:.3g}")
            if parts:
                out.append(f"- {title}, {col}: ours/paper " + ", ".join(parts) + ".")
    t1, t2 = s["tables"]["paper/t1"], s["tables"]["paper/t2"]
    rises = []
    for j, col in enumerate(COLUMNS):
        a, b = _num(t1["J_tau"][j]), _num(t2["J_tau"][j])
        if a is not None and b is not None:
            rises.append(f"{col} {b - a:+.3g}")
    out.append("- J_tau with noise minus without (1e6 N^2): " + ", ".join(rises) + "; the paper: about +4.4 in every "
               "case. ASB's rise comes through its measured-state regressor, DCAL's only through K_D s.")
    out.append("- Table 2's J_uv (0.0067-0.0070) equals the variance of the velocity noise on two channels "
               "(2 · 0.1²/3 = 0.0067): the paper most likely computed J on measured states (see the measured-state "
               "table); its DCAL perfect 0.0048 is below that floor (a scan error?).")
    out.append("- The paper's theta^(0) and the units of its Gamma are not stated: the adaptive J_psi depends on both "
               "(docs/calibration.md).")
    return out


def _num(cell):
    try:
        return float(cell)
    except (TypeError, ValueError):
        return None


def _claims(s: dict, jobs: dict) -> list[str]:
    t1, t2, t2d = s["tables"]["paper/t1"], s["tables"]["paper/t2"], s["tables"]["paper/t2deg"]
    lines = []
    ratios = {row: (_num(t1[row][0]), _num(t1[row][2])) for row in ROWS}
    rtxt = ", ".join(f"{row} {a / b:.3g}" for row, (a, b) in ratios.items() if a and b)
    lines.append(f"1. **No noise, adaptive ASB vs adaptive DCAL** (ratio ASB/DCAL): {rtxt}. The paper: "
                 "\"almost equal\" (ratios 1.0, 1.0, 1.22, 1.0).")
    beats = []
    for law, ia, ip in (("ASB", 0, 1), ("DCAL", 2, 3)):
        for row in ("J_uv", "J_r", "J_psi"):
            a, p = _num(t1[row][ia]), _num(t1[row][ip])
            if a is None or p is None:
                continue
            beats.append(f"{law} {row}: perfect {'<' if p < a else '>='} adaptive (×{a / p:.3g})")
    lines.append("   Perfect model vs adaptive: " + "; ".join(beats) + ".")
    asb_drift = [t2d[row][0] for row in ROWS]
    dcal = [t2d[row][2] for row in ROWS]
    si_drift = any(c == "drift" for c in t2[ROWS[0]])
    lines.append(f"2. **Drift with noise.** At the paper's gains in SI units (Gamma = 100 I) "
                 + ("no run is stopped by the drift bound |theta^3| > " f"{DRIFT_FACTOR:g} theta3 in 400 s: Table 2's ASB "
                    f"adaptive column has numbers ({', '.join(t2[row][0] for row in ROWS)}), not \"par. drift\"."
                    if not si_drift else "Table 2 already shows drift: " + ", ".join(t2[ROWS[0]]) + "."))
    asb_d, dcal_d = asb_drift[0] == "drift", dcal[0] == "drift"
    verdict = ("this reproduces the paper's finding (ASB drifts, DCAL stays bounded)" if asb_d and not dcal_d
               else "this does NOT match the paper's finding (ASB drift: %s, DCAL drift: %s)" % (asb_d, dcal_d))
    lines.append(f"   With the yaw parameters adapted in degree units (Gamma3 = Gamma6 = 100 (180/pi)^2 = 3.3e5 in SI) "
                 f"ASB adaptive gives {', '.join(asb_drift)} and DCAL adaptive {', '.join(dcal)}: {verdict}.")
    ext = s.get("extra", {})
    try:
        a = ext["paper/long/asb/none"]
        d = ext["paper/long/dcal/none"]

        lines.append(f"   Over {s['long_horizon']:g} s with noise and degree-unit yaw gains: ASB theta^3/theta3 ends at "
                     f"{a['theta3_final'] / PAPER.theta[2]:.3g} and theta^6/theta6 at {a['theta6_final'] / PAPER.theta[5]:.3g}; "
                     f"DCAL at {d['theta3_final'] / PAPER.theta[2]:.3g} and {d['theta6_final'] / PAPER.theta[5]:.3g}.")
    except (KeyError, TypeError):
        pass
    lines.append("3. **Expected drift rate** from (48) and the noise law: see the table below; DCAL's expected rate is 0 "
                 "(its regressor holds no measurement).")
    mods = s.get("modifications", {})
    if mods:
        parts = []
        for label, v in mods.items():
            job = jobs[label]
            name = job.variant[-1]
            noise = "noise" if job.kind == "t2mod" else "no noise"
            parts.append(f"{name} ({noise}): {v['status']}, J_psi {v['indices'].get('J_psi', float('nan')):.4g}")
        base_nn, base_n = s["tables"]["paper/t1deg"]["J_psi"][0], t2d["J_psi"][0]
        lines.append("4. **sigma- and e1-modification** (yaw gains in degree units, theta_bar = theta^(0)): "
                     + "; ".join(parts) + f". Without modification: J_psi {base_nn} (no noise), {base_n} (noise). "
                     "The drift of theta^3 over 2000 s is in drift_modifications.png.")
    da, dp = _num(t2["J_uv"][2]), _num(t2["J_uv"][3])
    if da and dp:
        lines.append(f"5. **Noisy DCAL adaptive vs perfect**: J_uv {da:.4g} vs {dp:.4g} (ratio {da / dp:.3g}; the paper "
                     "0.0067 vs 0.0048, ratio 1.40).")
    o = s["observer"]
    lines.append(f"6. **Observer study** (section 3.4): RMS velocity error after {o['nonlinear']['settle']:g} s, nonlinear observer "
                 f"u {o['nonlinear']['rms_u']:.4f}, v {o['nonlinear']['rms_v']:.4f} m/s; Kalman u {o['kalman']['rms_u']:.4f}, "
                 f"v {o['kalman']['rms_v']:.4f} m/s; differencing the noisy positions u {o['differencing']['rms_u']:.3f}, "
                 f"v {o['differencing']['rms_v']:.3f} m/s.")
    return lines


def render_report(s: dict, cfg: ReproduceConfig, jobs: dict) -> str:
    base = paper_scenario()
    L = ["# Reproduction of Fossen & Fjellstad, *Robust adaptive control of underwater vehicles*",
         "",
         f"Produced by `auv-cosim reproduce` in {s['wall_time_s']:.1f} s ({s['jobs']} co-simulation jobs of the five "
         f"FMUs, {len(schedule(jobs.values()))} distinct runs, Gauss-Seidel master at 2 Hz, on a process pool; "
         "the drift-rate analysis in-process). Every number "
         "below is computed by that command; the paper's values are transcribed in docs/paper-notes.md (\"Tables 1 and 2\").",
         "",
         "## Scenario (the paper does not state these)",
         "",
         "| choice | value | why |",
         "|---|---|---|",
         f"| way-points | {list(base.waypoints)} m | zig-zag: four 45° turns excite theta3, theta6; straight legs show drift |",
         f"| u_c, v_c | {base.u_c} m/s, {base.v_c} m/s | commanded sway brings the Munk moment and sway damping that put J_tau at the paper's ~4e6; DCAL stays stable |",
         f"| rho0 | {base.rho0} m | the smallest radius at which the crabbing vehicle does not circle a way-point |",
         f"| initial state | {base.initial_state} | on the cruise condition: no start-up transient |",
         f"| theta^(0) (adaptive) | {base.theta0_factor} theta | a {abs(1 - base.theta0_factor) * 100:.0f} % prior error; perfect-model cases use theta |",
         "| gains | Lambda = 0.1 I, K_D = 5000 I, K_p = Lambda K_D, K_d = K_D, K_f = 0, Gamma = 100 I | the paper (32)-(35) |",
         "| reference model | zeta = 1, w_n = 0.1 rad/s, T = T_f = 10 s | the paper |",
         "| noise (Table 2) | uniform, \\|eta_u\\|, \\|eta_v\\| <= 0.1 m/s, \\|eta_r\\| <= 0.1 deg/s, \\|eta_psi\\| <= 1 deg, seed 0 | (50)-(54); bounded zero-mean white |",
         f"| discretisation | controller/observer/guidance at {1 / base.step:g} Hz (ZOH out, Euler update of theta^, exact "
         f"ZOH filters); plant {base.integrator.method.value.upper()}, internal step {base.integrator.max_step:g} s | see models/ docstrings |",
         f"| \"par. drift\" | \\|theta^3\\| > {DRIFT_FACTOR:g} theta3 (a divergence bound of the master; other divergences "
         "are shown as \"diverged\") | the paper gives no criterion; theta^6 is not used: under ASB it rises to ~3 theta6 "
         "with and without noise (adaptation on the turns) |",
         f"| indices | true states vs desired, samples k = 1..{int(round((cfg.duration or base.duration) / base.step))} "
         "| a measured-state Table 2 follows |",
         "",
         "Details and the measurements behind each choice: `docs/calibration.md`.",
         ""]
    for key, title, paper in (("t1", "Table 1 — no noise", PAPER_TABLE1), ("t2", "Table 2 — noise (51)-(54)", PAPER_TABLE2)):
        for ps in cfg.parameter_sets:
            L += [f"## {title}, parameter set `{ps}`, Gamma = 100 I (SI)", "",
                  "Cells: ours / paper = ratio.", "", markdown_table(s["tables"][f"{ps}/{key}"], paper)]
    for key, title, paper in (("t1deg", "Table 1 variant — yaw gains in degree units", PAPER_TABLE1),
                              ("t2deg", "Table 2 variant — yaw gains in degree units", PAPER_TABLE2)):
        L += [f"## {title} (`paper` set)", "",
              "Gamma3 = Gamma6 = 100 (180/pi)^2 in SI: the update law of the yaw parameters written in degrees.", "",
              markdown_table(s["tables"][f"paper/{key}"], paper)]
    L += ["## Table 2 with the indices on *measured* states (`paper` set, Gamma = 100 I)", "",
          "J computed from u_m, v_m, r_m, psi_m instead of the true states. The noise alone contributes "
          "2 · 0.1²/3 = 0.0067 (m/s)² to J_uv, (0.1²/3) (deg/s)² to J_r and 1/3 deg² to J_psi; the paper's "
          "Table 2 J_uv of 0.0067–0.0070 matches that floor.", "",
          markdown_table(s["tables"]["paper/t2_measured"], PAPER_TABLE2)]
    L += [f"## Table 2 over {cfg.seeds} noise seeds (mean ± 95 % confidence half-width), `paper` set", "",
          markdown_table(s["tables"]["paper/mc"], None), "", "## The claims, measured", ""]
    L += _claims(s, jobs)
    L += ["", f"### Drift rate of theta^3 and theta^6 (straight cruise at 1 m/s, theta^(0) = theta, {cfg.drift_seeds} seeds "
          f"× {min(200.0, cfg.duration or 200.0):g} s)", "",
          "Predicted = the mean of (48) given the noise law and the closed loop's error moments (orchestrator/study/drift.py); "
          "direct = the noise-product terms alone (Gamma3 lambda b_r^2/3, Gamma6 lambda^2 b_psi^2/3).", "",
          "| case | theta3 direct | theta3 predicted | theta3 measured ± se | theta6 direct | theta6 predicted | theta6 measured ± se |",
          "|---|---|---|---|---|---|---|"]
    for r in s["drift"]:
        a, b = r["theta3"], r["theta6"]
        L.append(f"| {r['case']} | {a['direct']:.3g} | {a['predicted']:.3g} | {a['measured']:.3g} ± {a['se']:.2g} | "
                 f"{b['direct']:.3g} | {b['predicted']:.3g} | {b['measured']:.3g} ± {b['se']:.2g} |")

    L += ["", f"Units: kg m^2/s (theta3, per second of drift: kg m^2 per s) and kg m^2/s^2 (theta6). Compare with "
          f"the parameters themselves, theta3 = {PAPER.theta[2]:.0f} kg m^2 and theta6 = {PAPER.theta[5]:.0f} kg m^2/s: at "
          "Gamma = 100 the drift over 400 s is invisible, as docs/paper-notes.md warns (\"What is not reproduced\").", ""]
    ext = s.get("extra", {})
    L += ["## Beyond the paper: DCAL with the observer in the loop", "",
          "u^, v^ from noisy positions (±1 m) and accelerations instead of the measured u, v (noise (51)-(54) on the rest).", "",
          "| estimate used | case | status | J_uv | J_r | J_psi | J_tau |", "|---|---|---|---|---|---|---|"]
    for label, v in ext.items():
        job = jobs[label]
        if job.kind != "obsloop":
            continue
        estimate, case = job.variant
        J = v["indices"] or {}
        L.append(f"| {estimate} | {case} | {v['status']} | " + " | ".join(f"{J.get(r, float('nan')):.4g}" for r in ROWS) + " |")
    L += ["", "## Figures", "",
          "![Fig. 2](fig2_observer.png)", "", "![Fig. 5](fig5_parameters_no_noise.png)", "",
          "![Fig. 5, yaw gains in degrees](fig5_parameters_no_noise_yaw_deg.png)", "", "![Fig. 6](fig6_tracking.png)", "",
          "![Fig. 7](fig7_parameters_noise.png)", "", "![Fig. 8](fig8_dcal_noise.png)", "", "![path](path.png)", "",
          "![drift and modifications](drift_modifications.png)", "",
          "## Where we agree with the paper and where we cannot", ""]
    L += _agreement(s, cfg)
    L += ["", f"Parameter sets: {', '.join(PARAMETER_SET_NAMES)} (paper = App. B as printed; healey_lienard = Iz 13587, "
          "Y_r 3.0e-2 qL, Cd 0.00385).", ""]
    if s.get("failed_jobs"):
        L += ["## Runs that failed", ""] + [f"- `{k}`: {v}" for k, v in s["failed_jobs"].items()] + [""]
    return "\n".join(L)
