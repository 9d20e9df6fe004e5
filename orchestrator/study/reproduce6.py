"""The 6-DOF study: ``auv-cosim reproduce --dof 6 --out DIR``, through the five 6-DOF FMUs (Gauss-Seidel).

What runs (all on the diving-and-steering mission of :mod:`auvcosim.orchestrator.auv.mission`):

* Table 1 / Table 2: the paper's four controller cases without and with noise (the paper's bounds
  (50)-(53) on psi, u, v, r; the chosen bounds of :mod:`auvcosim.models.sensors6` on z, phi, theta,
  w, p, q), seven indices (J_tau over all six components); Table 2 also as the mean and 95 % interval
  over ``seeds`` noise seeds (seed 0 is the table's run);
* robustness: the same on the full Healey & Lienard plant (the controllers keep their Appendix-A model);
* drift: ASB and DCAL adaptive with noise and the diagonal rotational parameters adapted in degree
  units (Gamma x (180/pi)^2, as the 3-DOF study's yaw parameters), with sigma- and e1-modification; a parameter *drifts* when |theta^| exceeds 2 |theta|
  (the 3-DOF study's bound), where the master stops the run;
* the drift-rate prediction from the update law against the measured rate on a straight, level
  cruise (:mod:`.drift6`), in-process;
* figures: 3-D path, depth, attitude, tracking errors, parameter estimates; ``results.json``, ``report.md``.

The co-simulations are jobs of the 3-DOF study's runner (:func:`.reproduce.run_jobs`: the process pool,
longest first, equal runs shared); the in-process drift-rate analysis runs meanwhile in this process.
"""
from __future__ import annotations

import concurrent.futures as cf
import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6
from auvcosim.models.indices6 import INDEX6_NAMES, INDEX6_UNITS
from auvcosim.orchestrator.auv.auv_system import ensure_fmus
from auvcosim.orchestrator.auv.mission import (DIVE_WAYPOINTS, MISSION6_K_D, MISSION6_LAMBDA, ControllerCase,
                                               Mission6Config, MissionResult)
from auvcosim.orchestrator.auv.plots import pyplot
from auvcosim.orchestrator.cosim.interrupt import STOP

from .drift6 import cruise_mission6, measure_drift_rate6, predicted_drift_rate6
from .reproduce import (CASES, COLUMNS, Job, JobResult, check_study_config, markdown_table, monte_carlo_table,
                        run_jobs, schedule, write_interrupted, write_table_csv)
DEG2 = (180.0 / math.pi) ** 2
#: sigma and e1 gains of the modification runs: the 3-DOF study's (the leak is Gamma x gain: with the
#: degree-unit Gamma 3.3e5 the sigma leak is 0.33 1/s, stable under the 0.5 s forward-Euler update)
SIGMA_GAIN = 1e-6
E1_GAIN = 1e-4


@dataclass(frozen=True)
class Reproduce6Config:
    duration: float = 400.0
    seed: int = 0                   # the noise seed of the tables' runs
    drift_seeds: int = 4
    drift_duration: float = 200.0
    drift_settle: float = 300.0     # noise-free run to the cruise equilibrium of the prediction [s]
    seeds: int = 20                 # noise seeds (seed, seed + 1, ...) of Table 2's means and 95 % intervals
    workers: int | None = None      # process pool size (default: CPU count)
    step_timeout: float | None = None   # s: every co-simulation watched (--step-timeout)

    def __post_init__(self):
        check_study_config(self, "6-DOF reproduction")


#: the jobs' parameter-set tag (labels ``6dof/<kind>/...``)
STUDY6 = "6dof"


def degree_gamma(base: Mission6Config, gamma: float = 100.0) -> np.ndarray:
    """Gamma with the diagonal rotational parameters (M[p,p], M[q,q], M[r,r] and the D_l, D_q diagonal
    entries of p, q, r) x (180/pi)^2: the 3-DOF study's yaw parameters theta3 = M[r,r], theta6 = D_l[r,r]
    carried to roll and pitch. Products of inertia and cross-couplings keep 100."""
    S = base.structure
    entries = list(S.m_entries) + list(S.dl_entries) + list(S.dq_entries)
    return np.array([gamma * (DEG2 if (i == j and i >= 3) else 1.0) for i, j in entries])


#: The rotational parameters whose final estimate the drift variants report (theta^(T) / theta).
WATCHED = ("M[q,q]", "M[r,r]", "D_l[q,q]", "D_l[r,r]")

#: An estimate drifts when |theta^| exceeds DRIFT_FACTOR |theta| (the 3-DOF study's criterion); the run is
#: then stopped by the master's divergence bound on that estimate.
DRIFT_FACTOR = 2.0


def drift_bounds(m: Mission6Config) -> dict:
    """Divergence bounds |theta^_k| <= DRIFT_FACTOR |theta_k| on every estimate (adaptive runs)."""
    if not m.controller.adaptive:
        return {}
    return {("controller6", f"theta_hat[{k + 1}]"): DRIFT_FACTOR * abs(float(t))
            for k, t in enumerate(m.true_theta())}


def is_drift6(res: JobResult) -> bool:
    """A run stopped by one of the :func:`drift_bounds` (not by another divergence, e.g. a NaN)."""
    return (res.status == "diverged" and res.stop[:1] == ("controller6",) and res.stop[1].startswith("theta_hat[")
            and res.stop[2] is not None)


def _job(kind: str, variant: tuple, m: Mission6Config, keep: bool = True) -> Job:
    bounds = tuple((i, v, b) for (i, v), b in drift_bounds(m).items())
    return replace(Job.of(STUDY6, kind, variant, m, bounds), keep_signals=keep)


def _noise(seed: int) -> s6.Sensor6Config:
    return s6.Sensor6Config(planar=sn.PAPER_NOISE.with_values(seed=seed))


#: the drift variants: label, law, modification, gain (Gamma in degree units, noise)
VARIANTS = (("ASB, Gamma deg", "asb", "none", 0.0), ("DCAL, Gamma deg", "dcal", "none", 0.0),
            ("ASB, Gamma deg, sigma", "asb", "sigma", SIGMA_GAIN), ("ASB, Gamma deg, e1", "asb", "e1", E1_GAIN))
#: the tables' groups of the four cases: key, plant, noise
GROUPS = (("t1", "appendix_a", False), ("t2", "appendix_a", True), ("hl_t1", "healey_lienard", False),
          ("hl_t2", "healey_lienard", True))


def build_jobs6(cfg: Reproduce6Config) -> list[Job]:
    """The study's co-simulations: the four groups of Tables 1-2 and robustness, the drift variants and
    Table 2's seeds (indices only; the tables' seed is the Table 2 run itself, shared by the runner)."""
    base = Mission6Config(duration=cfg.duration)
    jobs = []
    for key, plant, noisy in GROUPS:
        m = replace(base, plant=plant, sensors=_noise(cfg.seed) if noisy else s6.Sensor6Config())
        jobs += [_job(key, (c.name.lower(),), m.with_case(c)) for c in CASES]
    gam = degree_gamma(base)
    for label, law, mod, gain in VARIANTS:
        ctrl = replace(base.controller, law=law, adaptive=True, Gamma=gam, modification=mod, mod_gain=gain)
        jobs.append(_job("variant", (label,), replace(base, sensors=_noise(cfg.seed), controller=ctrl)))
    for seed in range(cfg.seed, cfg.seed + cfg.seeds):
        m = replace(base, sensors=_noise(seed))
        jobs += [_job("mc", (c.name.lower(), seed - cfg.seed), m.with_case(c), keep=False) for c in CASES]
    return jobs


def drifting(res: MissionResult) -> list[str]:
    """Parameters whose estimate exceeded DRIFT_FACTOR |theta| (names of the structure)."""
    cfg = res.config
    th = cfg.true_theta()
    return [name for k, name in enumerate(cfg.structure.names)
            if np.any(np.abs(res[f"theta_hat{k + 1}"]) > DRIFT_FACTOR * abs(th[k]))]


def final_ratios(res: MissionResult) -> dict:
    """theta^(T) / theta of the :data:`WATCHED` parameters."""
    S, th = res.config.structure, res.config.true_theta()
    return {w: float(res[f"theta_hat{S.names.index(w) + 1}"][-1] / th[S.names.index(w)]) for w in WATCHED}


def _row_cells(res: MissionResult) -> dict:
    if res.indices:
        return {k: f"{res.indices[k]:.6g}" for k in INDEX6_NAMES}
    cell = "drift" if drifting(res) else "failed"
    return {k: cell for k in INDEX6_NAMES}


def write_table(path: Path, results: dict, drift_row: bool = False) -> dict:
    """CSV: rows = indices (+ 'drifting parameters'), columns = the four cases."""
    tab = {k: [_row_cells(results[c])[k] for c in CASES] for k in INDEX6_NAMES}
    if drift_row:
        tab["drifting parameters"] = [str(len(drifting(results[c]))) for c in CASES]
    write_table_csv(tab, path)
    return tab


UNITS6 = dict(zip(INDEX6_NAMES, INDEX6_UNITS))


def _md_table(tab: dict) -> str:
    return markdown_table(tab, None, UNITS6)


def _figures(t1: dict, t2: dict, out: Path) -> list[str]:
    plt = pyplot()
    files = []
    deg = 180.0 / math.pi
    asb, dcal = t1[ControllerCase.ASB_ADAPTIVE], t1[ControllerCase.DCAL_ADAPTIVE]
    fig = plt.figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    wp = np.array(DIVE_WAYPOINTS)
    ax.plot(wp[:, 1], wp[:, 0], -wp[:, 2], "k--o", ms=3, label="way-points")
    for res, lab in ((asb, "ASB adaptive"), (dcal, "DCAL adaptive")):
        ax.plot(res["y"], res["x"], -res["z"], label=lab)
    ax.set_xlabel("east y [m]")
    ax.set_ylabel("north x [m]")
    ax.set_zlabel("-z [m]")
    ax.legend()
    fig.savefig(out / "path3d.png", dpi=110)
    plt.close(fig)
    files.append("path3d.png")

    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for res, lab in ((asb, "ASB adaptive"), (dcal, "DCAL adaptive"), (t2[ControllerCase.ASB_ADAPTIVE], "ASB adaptive, noise")):
        axs[0].plot(res["t"], res["z"], label=lab)
        axs[1].plot(res["t"], res["z"] - res["pos_d2"], label=lab)
    axs[0].plot(asb["t"], asb["pos_d2"], "k--", label="z_d")
    axs[0].invert_yaxis()
    axs[0].set_ylabel("depth z [m]")
    axs[1].set_ylabel("z - z_d [m]")
    axs[1].set_xlabel("t [s]")
    axs[0].legend(fontsize=7)
    fig.savefig(out / "depth.png", dpi=110)
    plt.close(fig)
    files.append("depth.png")

    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for i, (name, dname) in enumerate((("phi", "pos_d3"), ("theta", "pos_d4"), ("psi", "pos_d5"))):
        for res, lab in ((asb, "ASB adaptive"), (dcal, "DCAL adaptive")):
            axs[i].plot(res["t"], res[name] * deg, label=lab)
        axs[i].plot(asb["t"], asb[dname] * deg, "k--", label=f"{name}_d")
        axs[i].set_ylabel(f"{name} [deg]")
    axs[0].legend(fontsize=7)
    axs[2].set_xlabel("t [s]")
    fig.savefig(out / "attitude.png", dpi=110)
    plt.close(fig)
    files.append("attitude.png")

    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for case, res in t1.items():
        lab = COLUMNS[CASES.index(case)]
        axs[0].plot(res["t"], res["u"] - res["rate_d0"], label=lab)
        axs[1].plot(res["t"], np.angle(np.exp(1j * (res["psi"] - res["pos_d5"]))) * deg, label=lab)
        axs[2].plot(res["t"], (res["theta"] - res["pos_d4"]) * deg, label=lab)
    for a, lab in zip(axs, ("u - u_d [m/s]", "psi - psi_d [deg]", "theta - theta_d [deg]")):
        a.set_ylabel(lab)
    axs[0].legend(fontsize=7)
    axs[2].set_xlabel("t [s]")
    fig.savefig(out / "errors.png", dpi=110)
    plt.close(fig)
    files.append("errors.png")
    return files


def _estimates_figure(runs: dict, out: Path) -> str:
    plt = pyplot()
    fig, axs = plt.subplots(len(runs), 1, figsize=(8, 3 * len(runs)), sharex=True, squeeze=False)
    for ax, (label, res) in zip(axs[:, 0], runs.items()):
        th = res.config.true_theta()
        names = res.config.structure.names
        drift = set(drifting(res))
        for k, name in enumerate(names):
            if name in drift or name in ("M[q,q]", "M[r,r]", "M[u,u]", "D_l[r,r]"):
                ax.plot(res["t"], res[f"theta_hat{k + 1}"] / th[k], label=name)
        ax.set_ylabel("theta^ / theta")
        ax.set_title(label, fontsize=9)
        ax.legend(fontsize=6, ncol=3)
    axs[-1, 0].set_xlabel("t [s]")
    fig.savefig(out / "estimates.png", dpi=110)
    plt.close(fig)
    return "estimates.png"


def reproduce6(out_dir, cfg: Reproduce6Config = Reproduce6Config(), fmu_dir=None, progress=None) -> dict:
    """Run the 6-DOF study through the FMUs and write tables, figures, results.json and report.md."""
    t0 = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fmus = ensure_fmus(fmu_dir)
    noise = _noise(cfg.seed)
    base = Mission6Config(duration=cfg.duration)
    jobs = build_jobs6(cfg)
    if cfg.step_timeout is not None:
        jobs = [replace(j, step_timeout=cfg.step_timeout) for j in jobs]
    with cf.ThreadPoolExecutor(max_workers=1) as side:
        # the pool's worker processes run the co-simulations; meanwhile this process runs the in-process
        # drift-rate analysis (the two cores are shared, as in the 3-DOF study)
        pending = side.submit(run_jobs, jobs, fmus["plant6"].parent, cfg.workers, progress)
        rate_rows = _drift_rates(base, noise, cfg) if STOP.signal is None else []
        done = pending.result()
    if STOP.signal is not None:    # a signal (cosim.pool.run_batch): what finished, marked; no tables
        return write_interrupted(out, jobs, done, STOP.signal, time.perf_counter() - t0, INDEX6_NAMES)
    failures = []
    results = {}
    for job in jobs:
        r = done[job.label]
        if job.kind == "mc":
            continue
        res = MissionResult(job.mission, r.signals, r.indices, r.wall_time)
        if r.status != "ok" and not drifting(res):
            failures.append(f"{r.status}: {r.error}")
        results[job.label] = res
    groups = {key: {c: results[f"{STUDY6}/{key}/{c.name.lower()}"] for c in CASES} for key, _, _ in GROUPS}
    tables = {
        "table1": write_table(out / "table1.csv", groups["t1"]),
        "table2": write_table(out / "table2.csv", groups["t2"], drift_row=True),
        "robustness_table1": write_table(out / "robustness_table1.csv", groups["hl_t1"]),
        "robustness_table2": write_table(out / "robustness_table2.csv", groups["hl_t2"], drift_row=True),
    }
    mc_mean, _ = monte_carlo_table(done, cfg.seeds, f"{STUDY6}/mc", INDEX6_NAMES, is_drift6)
    tables["table2_seeds"] = mc_mean
    write_table_csv(mc_mean, out / "table2_seeds.csv")
    failures += [f"{r.status}: {r.error}" for label, r in done.items()
                 if label.startswith(f"{STUDY6}/mc/") and r.status != "ok" and not is_drift6(r)]
    variants = {label: results[f"{STUDY6}/variant/{label}"] for label, _, _, _ in VARIANTS}
    lines = ["variant," + ",".join(INDEX6_NAMES) + ",drifting parameters,stopped at t [s],"
             + ",".join(f"final {w} / true" for w in WATCHED)]
    for label, res in variants.items():
        cells = _row_cells(res)
        lines.append(f"{label}," + ",".join(cells[k] for k in INDEX6_NAMES)
                     + f",{' '.join(drifting(res)) or '-'},{res['t'][-1]:g},"
                     + ",".join(f"{r:.4f}" for r in final_ratios(res).values()))
    (out / "drift_variants.csv").write_text("\n".join(lines) + "\n")
    (out / "drift_rates.csv").write_text(
        "law,parameter,theta,predicted_rate,direct,induced,measured_rate,std_error\n"
        + "".join(f"{r['law']},{r['parameter']},{r['theta']:.6g},{r['predicted']:.6g},{r['direct']:.6g},"
                  f"{r['induced']:.6g},{r['measured']:.6g},{r['std_error']:.3g}\n" for r in rate_rows))

    figures = _figures(groups["t1"], groups["t2"], out)
    figures.append(_estimates_figure({"ASB adaptive, noise, Gamma deg": variants["ASB, Gamma deg"],
                                      "DCAL adaptive, noise, Gamma deg": variants["DCAL, Gamma deg"]}, out))
    summary = {
        "tables": tables,
        "variants": {k: dict(_row_cells(v), drifting=drifting(v), stopped_at=float(v["t"][-1]),
                             final_ratio=final_ratios(v)) for k, v in variants.items()},
        "drift_rates": rate_rows,
        "figures": figures,
        "cosimulations": len(schedule(jobs)),
        "seeds": cfg.seeds,
        "wall_time_s": time.perf_counter() - t0,
        "failed": failures,
    }
    (out / "results.json").write_text(json.dumps(summary, indent=2))
    (out / "report.md").write_text(render_report6(summary, cfg))
    return summary


def _drift_rates(base: Mission6Config, noise: s6.Sensor6Config, cfg: Reproduce6Config) -> list[dict]:
    """Drift rate: the prediction from the update law against the measurement, straight level cruise."""
    gam = degree_gamma(base)
    rate_rows = []
    for law in ("asb", "dcal"):
        ctrl = replace(base.controller, law=law, adaptive=True, Gamma=gam)
        cm = cruise_mission6(replace(base, sensors=noise, controller=ctrl), duration=cfg.drift_duration)
        pred = predicted_drift_rate6(cm, settle=cfg.drift_settle)
        meas = measure_drift_rate6(cm, seeds=range(cfg.drift_seeds), settle=min(40.0, 0.5 * cfg.drift_duration))
        th = cm.true_theta()
        for k, name in enumerate(cm.structure.names):
            rate_rows.append(dict(law=law, parameter=name, theta=float(th[k]), predicted=float(pred.rate[k]),
                                  direct=float(pred.direct[k]), induced=float(pred.induced[k]),
                                  measured=float(meas.rate[k]), std_error=float(meas.std_error[k])))
    return rate_rows


def _top_rates(rows: list, law: str, n: int = 6) -> list:
    rows = [r for r in rows if r["law"] == law]
    return sorted(rows, key=lambda r: -abs(r["predicted"] / r["theta"]) if r["theta"] else 0.0)[:n]


def render_report6(s: dict, cfg: Reproduce6Config) -> str:
    t = s["tables"]
    lam = ", ".join(f"{x:g}" for x in MISSION6_LAMBDA)
    kd = ", ".join(f"{x:g}" for x in MISSION6_K_D)
    out = [
        "# 6-DOF study: ASB and DCAL on a diving and steering NPS AUV II",
        "",
        f"Generated by `auv-cosim reproduce --dof 6` in {s['wall_time_s']:.1f} s ({s['cosimulations']} co-simulations "
        "through the five 6-DOF FMUs, Gauss-Seidel, 2 Hz).",
        "",
        "## Choices (the paper is silent on them)",
        "",
        "| choice | value | why |",
        "|---|---|---|",
        "| vehicle | 6-DOF NPS AUV II, Healey & Lienard (1993) via MSS `npsauv.m`, Appendix-A form | the paper's model structure; speed-dependent derivatives at U0 = 1 m/s with the added-mass Coriolis part subtracted (same linearisation as the full equations) |",
        "| true vehicle (robustness) | the full Healey & Lienard equations, tau in R^6 | the regressor does not represent it exactly |",
        f"| mission | way-points {DIVE_WAYPOINTS} (x, y, z in m), 1 m/s, rho0 = 10 m, {cfg.duration:g} s | dive to 10 m, zig-zag 10-20 m, climb to 5 m |",
        "| controlled coordinates | u, v velocity; z, phi, theta, psi position | phi_d = 0; theta_d the clipped flight-path angle of the depth reference (|theta_c| <= 15 deg) |",
        f"| Lambda | ({lam}) 1/s | paper 0.1 on surge/sway/roll/yaw; 0.3 on heave and pitch so DCAL's K_p beats the Munk pitch moment |",
        f"| K_D | ({kd}) | paper 5000; heave and pitch 0.55 M_ii (the bandwidth of the paper's yaw channel) |",
        "| Gamma | 100 (SI); drift variants x (180/pi)^2 on the diagonal roll/pitch/yaw entries of M, D_l, D_q | as the 3-DOF study's yaw parameters |",
        "| theta^(0) (adaptive) | 0.8 theta | as the 3-DOF reproduction |",
        "| noise | paper (50)-(53) on psi, u, v, r; chosen: z 0.1 m, phi/theta 0.5 deg, w 0.1 m/s, p/q 0.1 deg/s | one stream for the 3-DOF channels, a second for the added ones |",
        "",
        "## Table 1 (no noise)",
        "",
        _md_table(t["table1"]),
        "## Table 2 (noise)",
        "",
        f"Noise seed {cfg.seed}:",
        "",
        _md_table(t["table2"]),
        f"Mean ± 95 % confidence half-width (Student t) over {s['seeds']} noise seeds ({cfg.seed} to "
        f"{cfg.seed + s['seeds'] - 1}; drifted runs counted and left out):",
        "",
        _md_table(t["table2_seeds"]),
        "## Robustness: the full Healey & Lienard plant, no noise / noise",
        "",
        _md_table(t["robustness_table1"]),
        _md_table(t["robustness_table2"]),
        "## Drift",
        "",
        "With the paper's Gamma = 100 I in SI units the estimates move little in 400 s (Table 2's row "
        "'drifting parameters'). With the rotational parameters adapted in degree units:",
        "",
        "| variant | J_psi | J_theta | J_z | drifting parameters (|theta^| > 2 |theta|; the run stops there) | "
        + " | ".join(f"{w}(T)/{w}" for w in WATCHED) + " |",
        "|---|---|---|---|---|" + "---|" * len(WATCHED),
    ]
    for k, v in s["variants"].items():
        stop = f" (stopped at {v['stopped_at']:g} s)" if v["J_psi"] == "drift" else ""
        out.append(f"| {k} | {v['J_psi']} | {v['J_theta']} | {v['J_z']} | {', '.join(v['drifting']) or 'none'}{stop} | "
                   + " | ".join(f"{r:.3f}" for r in v["final_ratio"].values()) + " |")
    out += ["", "Mean noise-driven rate of the estimates on a straight, level cruise at 10 m (Gamma in degree units): "
            "predicted from the update law (second-order expansion over the noise, `orchestrator/study/drift6.py`) "
            "against measured (mean slope over seeds, noise-free slope subtracted). The six largest relative rates:", ""]
    for law in ("asb", "dcal"):
        out += [f"**{law.upper()}**", "", "| parameter | theta | predicted rate [1/s] | of which direct | measured | std. error |",
                "|---|---|---|---|---|---|"]
        for r in _top_rates(s["drift_rates"], law):
            out.append(f"| {r['parameter']} | {r['theta']:.4g} | {r['predicted']:.3g} | {r['direct']:.3g} | "
                       f"{r['measured']:.3g} | {r['std_error']:.2g} |")
        out.append("")
    out += ["Time for a predicted ASB rate to carry an estimate from theta to 2 theta (theta / rate): "
            + ", ".join(f"{r['parameter']} {r['theta'] / r['predicted']:.0f} s" for r in s["drift_rates"]
                        if r["law"] == "asb" and r["parameter"] in WATCHED and r["predicted"] > 0) + ".", "",
            "DCAL's regressor sees desired states only, so no product of two noise terms enters its update and "
            "its predicted rate is zero; ASB's takes the measured velocity and the measured pose errors.", "",
            "## Figures", ""] + [f"![{f}]({f})" for f in s["figures"]] + [""]
    return "\n".join(out)
