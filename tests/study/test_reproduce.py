"""The paper's claims, each measured (shorter horizons where needed), and the reproduction pipeline."""
import math
from dataclasses import replace

import numpy as np
import pytest

from auvcosim.models import controllers as ctl
from auvcosim.models import sensors as sn
from auvcosim.models.params import PAPER
from auvcosim.orchestrator.auv.auv_system import run_cosim
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
from auvcosim.orchestrator.auv.mission import ControllerCase
from auvcosim.orchestrator.study.reproduce import (CASES, DRIFT_FACTOR, GAMMA_DEG, ReproduceConfig, observer_study,
                                             paper_scenario, reproduce)

BASE = paper_scenario()


def test_claim1_perfect_model_beats_adaptive_without_noise(built_fmus):
    """Section 4.3.1 through the FMUs: the perfect-model laws beat their adaptive counterparts."""
    J = {case: run_cosim(BASE.with_case(case, duration=200.0), built_fmus)[0].indices for case in ControllerCase}
    for law in ("ASB", "DCAL"):
        ad, pf = J[ControllerCase[f"{law}_ADAPTIVE"]], J[ControllerCase[f"{law}_PERFECT"]]
        for row in ("J_uv", "J_r", "J_psi"):
            assert pf[row] < ad[row], (law, row)
    # J_tau of the perfect-model cases at the paper's level (Table 1: 4.56) -- the scenario's purpose
    assert 3.0 < J[ControllerCase.DCAL_PERFECT]["J_tau"] < 6.0


def test_claim2_asb_drifts_with_noise_dcal_stays_bounded(built_fmus):
    """With noise (51)-(54) and the yaw gains in degree units, ASB's theta^3 leaves [0, 2 theta3]
    within 400 s (the master stops it as a divergence) while DCAL's estimates stay bounded."""
    bounds = {("controller", "theta_hat[3]"): DRIFT_FACTOR * PAPER.theta[2]}
    noisy = replace(BASE, sensors=sn.PAPER_NOISE)
    mk = lambda law: replace(noisy, controller=ctl.ControllerConfig(law=law, Gamma=GAMMA_DEG))  # noqa: E731
    asb, raw = run_cosim(mk("asb"), built_fmus, bounds=bounds)
    assert raw.status == "diverged" and "theta_hat[3]" in str(raw.error)
    dcal, raw = run_cosim(mk("dcal"), built_fmus, bounds=bounds)
    assert raw.status == "ok"
    th = np.column_stack([dcal[f"theta_hat{i}"] for i in range(1, 9)]) / PAPER.theta
    assert np.all((th > 0.1) & (th < 2.5))          # bounded (theta4, theta6 adapt on the turns)
    assert 0.5 < th[:, 2].min() and th[:, 2].max() < 1.0   # and theta^3 does not drift
    # without noise the same ASB run does not drift: the noise is the cause
    clean, raw = run_cosim(replace(mk("asb"), sensors=sn.NO_NOISE), built_fmus, bounds=bounds)
    assert raw.status == "ok"


@pytest.mark.parametrize("mod,gain", [("sigma", 1e-6), ("e1", 1e-4)])
def test_claim4_modifications_stop_the_drift(mod, gain):
    """sigma- and e1-modification keep ASB's theta^3 near theta^(0) where plain ASB drifts (in-process,
    bit-identical to the co-simulation)."""
    noisy = replace(BASE, sensors=sn.PAPER_NOISE, duration=600.0)
    th0 = tuple(0.8 * PAPER.theta)
    plain = run_closed_loop(replace(noisy, controller=ctl.ControllerConfig(law="asb", Gamma=GAMMA_DEG)))
    fixed = run_closed_loop(replace(noisy, controller=ctl.ControllerConfig(
        law="asb", Gamma=GAMMA_DEG, modification=mod, mod_gain=gain, theta_bar=th0)))
    assert plain["theta_hat3"][-1] > DRIFT_FACTOR * PAPER.theta[2]
    assert fixed["theta_hat3"].max() < 1.2 * PAPER.theta[2]
    assert all(np.isfinite(list(fixed.indices.values())))


def test_claim5_noisy_dcal_adaptive_close_to_perfect():
    noisy = replace(BASE, sensors=sn.PAPER_NOISE)
    ad = run_closed_loop(noisy.with_case(ControllerCase.DCAL_ADAPTIVE)).indices
    pf = run_closed_loop(noisy.with_case(ControllerCase.DCAL_PERFECT)).indices
    assert 1.0 < ad["J_uv"] / pf["J_uv"] < 1.5     # the paper: 0.0067 / 0.0048 = 1.40


def test_measured_state_indices_carry_the_noise_floor():
    """On measured states J_uv carries the noise variance 2 b^2/3 (b = 0.1 m/s), the level of the
    paper's Table 2 J_uv; on true states it does not."""
    from auvcosim.orchestrator.auv.layout import mission_indices

    res = run_closed_loop(replace(BASE, sensors=sn.PAPER_NOISE).with_case(ControllerCase.DCAL_PERFECT))
    true, meas = mission_indices(res.signals), mission_indices(res.signals, measured=True)
    floor = 2 * 0.1 ** 2 / 3
    assert true["J_uv"] < 0.5 * floor
    assert meas["J_uv"] == pytest.approx(floor + true["J_uv"], rel=0.15)   # noise independent of the error
    assert meas["J_tau"] == true["J_tau"]


def test_claim6_observer_beats_differencing(built_fmus):
    """Section 3.4 through the FMUs: +-1 m position noise, K10 = 0.001 I, K20 = I, 2 Hz."""
    res = observer_study(built_fmus, duration=200.0)
    for method in ("nonlinear", "kalman"):
        for ax in ("rms_u", "rms_v"):
            assert res[method][ax] < 0.05 * res["differencing"][ax], (method, ax)
    assert res["differencing"]["rms_u"] > 1.0     # differencing +-1 m noise at 2 Hz: ~ sqrt(2/3)/0.5 m/s


def test_reproduce_pipeline_smoke(built_fmus, tmp_path):
    """The whole pipeline at a short horizon: every table, figure and the report are written."""
    cfg = ReproduceConfig(parameter_sets=("paper",), seeds=2, workers=2, duration=20.0, long_horizon=20.0,
                          drift_seeds=2)
    s = reproduce(tmp_path, cfg, fmu_dir=built_fmus["plant"].parent)
    assert not s["failed_jobs"]
    for f in ("table1.csv", "table2.csv", "report.md", "results.json", "fig2_observer.png",
              "fig5_parameters_no_noise.png", "fig6_tracking.png", "fig7_parameters_noise.png", "fig8_dcal_noise.png",
              "path.png", "drift_modifications.png"):
        assert (tmp_path / f).stat().st_size > 0, f
    rows = (tmp_path / "table1.csv").read_text().splitlines()
    assert rows[0] == "index,ASB adaptive,ASB perfect,DCAL adaptive,DCAL perfect"
    assert [r.split(",")[0] for r in rows[1:]] == ["J_uv", "J_r", "J_psi", "J_tau"]
    report = (tmp_path / "report.md").read_text()
    assert "Table 1" in report and "Table 2" in report and "The claims, measured" in report


def test_run_jobs_on_the_pool_matches_serial_and_reports_a_failing_job_without_losing_the_others(built_fmus):
    from auvcosim.orchestrator.study.reproduce import Job, run_jobs

    short = replace(BASE, duration=10.0)
    jobs = [Job("a", short.with_case(ControllerCase.ASB_ADAPTIVE)),
            Job("bad", short, bounds=(("controller", "no_such_variable", 1.0),)),
            Job("b", short.with_case(ControllerCase.DCAL_PERFECT)),
            Job("a again", short.with_case(ControllerCase.ASB_ADAPTIVE))]     # the same run as "a"
    fmu_dir = built_fmus["plant"].parent
    seen, streamed = [], []
    pooled = run_jobs(jobs, fmu_dir, workers=2, progress=lambda k, n: seen.append((k, n)), on_result=streamed.append)
    serial = run_jobs(jobs, fmu_dir, workers=1)
    assert list(pooled) == list(serial) == ["a", "bad", "b", "a again"] and seen[-1] == (4, 4)
    assert sorted(r.label for r in streamed) == sorted(pooled) and all(pooled[r.label] is r for r in streamed)
    assert pooled["a again"].label == "a again" and pooled["a again"].indices == pooled["a"].indices
    assert pooled["bad"].status == "error" and "no_such_variable" in pooled["bad"].error
    assert serial["bad"].status == "error"
    for label in ("a", "b"):
        assert pooled[label].status == serial[label].status == "ok", (pooled[label].error, serial[label].error)
        assert pooled[label].indices == serial[label].indices
        for name, values in serial[label].signals.items():
            assert np.array_equal(pooled[label].signals[name], values), (label, name)


def test_schedule_runs_each_distinct_mission_once_longest_first():
    from auvcosim.orchestrator.study.reproduce import build_jobs, schedule

    jobs = build_jobs(ReproduceConfig())
    groups = schedule(jobs)
    assert sorted(j.label for g in groups for j in g) == sorted(j.label for j in jobs)
    for g in groups:
        assert all(j.mission == g[0].mission and j.bounds == g[0].bounds for j in g)
    firsts = [(g[0].mission, g[0].bounds) for g in groups]
    assert len(set(firsts)) == len(firsts)                      # no run twice
    shared = sorted(tuple(sorted(j.label for j in g)) for g in groups if len(g) > 1)
    assert shared == sorted((f"paper/mc/{c.name.lower()}/0", f"paper/t2/{c.name.lower()}") for c in CASES)
    durations = [g[0].mission.duration for g in groups]
    assert durations == sorted(durations, reverse=True) and durations[0] > durations[-1]


def test_the_figures_draw_only_runs_whose_jobs_keep_their_signals(tmp_path):
    from auvcosim.orchestrator.study.reproduce import FIGURE_RUNS, _figures, build_jobs

    asked = []

    def ready(labels):
        asked.extend(labels)
        return {}                        # nothing arrived: every figure is skipped, none is drawn

    _figures({}, {}, tmp_path, ready)
    assert asked and set(asked) == FIGURE_RUNS and not list(tmp_path.iterdir())
    keep = {j.label for j in build_jobs(ReproduceConfig()) if j.keep_signals}
    assert FIGURE_RUNS <= keep and {f"paper/t2/{c.name.lower()}" for c in CASES} <= keep
    assert not any(label.startswith(("paper/mc/", "healey_lienard/")) for label in keep)


def test_committed_tables_hold_on_this_machine():
    """docs/reproduction/results.json was written on another machine: the Table 1 missions and Table 2's
    adaptive ones, run here (in-process, which the co-simulation equals bit for bit), print the committed
    cells or are within RESULTS_RTOL of them (fmus/tolerance.py: a one-ulp change of the initial state
    moves these indices by at most 1.7e-13 relative)."""
    import json
    from pathlib import Path

    from auvcosim.fmus.tolerance import RESULTS_RTOL, printed_within
    from auvcosim.orchestrator.study.reproduce import COLUMNS, ROWS, build_jobs

    committed = json.loads((Path(__file__).resolve().parents[2] / "docs" / "reproduction" / "results.json")
                           .read_text())["tables"]
    jobs = {j.label: j for j in build_jobs(ReproduceConfig(parameter_sets=("paper",), seeds=2))}
    bad = []
    for kind, cases in (("t1", CASES), ("t2", (ControllerCase.ASB_ADAPTIVE, ControllerCase.DCAL_ADAPTIVE))):
        for case in cases:
            J = run_closed_loop(jobs[f"paper/{kind}/{case.name.lower()}"].mission).indices
            for row in ROWS:
                cell = committed[f"paper/{kind}"][row][CASES.index(case)]
                if not printed_within(J[row], cell):
                    bad.append(f"paper/{kind} {row} {COLUMNS[CASES.index(case)]}: {J[row]!r} vs {cell}")
    assert bad == [], f"beyond {RESULTS_RTOL}: {bad}"
