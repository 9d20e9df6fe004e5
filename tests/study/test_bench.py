"""The speed work: fast paths equal the checked ones bit for bit, the step profile adds up, and the
benchmark machinery returns every figure (no timing targets asserted: machines are shared and noisy)."""
import math
import warnings

import numpy as np
import pytest

from auvcosim.models import sensors as sn
from auvcosim.models.integration import IntegratorConfig, integrate_step, rk4_step, substeps
from auvcosim.models.params import parameter_set
from auvcosim.models.plant import _vehicle_rk4, vehicle_rhs
from auvcosim.orchestrator.auv.auv_system import run_cosim
from auvcosim.orchestrator.auv.mission import ControllerCase, MissionConfig


def _bits(a):
    return np.asarray(a, dtype=float).view(np.int64)


@pytest.mark.parametrize("pset", ["paper", "healey_lienard"])
def test_fast_plant_rk4_is_bit_identical_to_the_generic_rk4(pset):
    p = parameter_set(pset)
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(1500):
        x = rng.normal(size=6) * rng.choice([0.1, 1.0, 5.0])
        tau = rng.normal(size=3) * rng.choice([1.0, 100.0, 1e4])
        h, n_sub = float(rng.choice([0.05, 0.3, 0.5, 1.0])), int(rng.integers(1, 15))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                ref = rk4_step(vehicle_rhs, 0.0, x, h, tau, p, n_sub)
            except (RuntimeWarning, ValueError):   # overflowed: nothing to compare
                continue
        assert np.array_equal(_bits(_vehicle_rk4(0.0, x, h, tau, p, n_sub)), _bits(ref))
        checked += 1
    assert checked > 1000


def test_integrate_step_takes_the_fast_path_for_the_plant_only():
    p = parameter_set("paper")
    x, tau = np.array([1.0, 2.0, 0.3, 1.2, -0.1, 0.02]), np.array([50.0, -20.0, 10.0])
    cfg = IntegratorConfig(max_step=0.03)
    got = integrate_step(vehicle_rhs, 0.0, x, 0.5, tau, p, cfg)
    assert np.array_equal(_bits(got), _bits(rk4_step(vehicle_rhs, 0.0, x, 0.5, tau, p, substeps(0.5, 0.03))))
    assert not hasattr(lambda t, x, u, p: x, "_rk4_fast")


def _sample_run(state, cfg, times, truth):
    out = []
    for t in times:
        state, m = sn.sensor_step(state, truth + t, t, cfg)
        out.append(m)
    return state, np.array(out)


def test_sensor_generator_memo_changes_nothing():
    """Parked generators (hit) and rebuilt ones (miss, e.g. after a restore) give the same noise."""
    cfg = sn.SensorConfig(seed=11, bound_x=1.0, bound_ax=0.5, sample_period=0.5)
    truth = np.linspace(-1.0, 1.0, 9)
    times = [0.3 * k for k in range(40)]          # not a divisor: holds and skipped instants
    s0 = sn.sensor_initial_state(cfg)
    sn._PARKED.clear()
    end_hit, m_hit = _sample_run(s0, cfg, times, truth)
    ref = []
    state = s0
    for t in times:                                # every call rebuilds its generator from the words
        sn._PARKED.clear()
        state, m = sn.sensor_step(state, truth + t, t, cfg)
        ref.append(m)
    assert np.array_equal(_bits(m_hit), _bits(np.array(ref)))
    assert np.array_equal(_bits(end_hit), _bits(state))
    # the noise is still the generator's sequence: draw_noise on a fresh generator
    state, m = s0, []
    for k in range(5):
        state, mk = sn.sensor_step(state, np.zeros(9), 0.5 * k, cfg)
        m.append(mk)
    eta = sn.draw_noise(sn.seeded_rng(11), cfg, 5)
    expected = sn.true_output(np.zeros(9), cfg) + eta
    assert np.array_equal(_bits(m), _bits(expected))


def test_sensor_memo_is_bounded():
    cfg = sn.SensorConfig(seed=0)
    for seed in range(sn._PARKED_MAX + 20):
        sn.sensor_step(sn.sensor_initial_state(sn.SensorConfig(seed=seed)), np.zeros(9), 0.0, cfg)
    assert len(sn._PARKED) <= sn._PARKED_MAX


def test_step_profile_is_off_by_default_and_changes_no_result(built_fmus):
    cfg = MissionConfig(duration=10.0, sensors=sn.SensorConfig(seed=2)).with_case(ControllerCase.DCAL_ADAPTIVE)
    _, plain = run_cosim(cfg, built_fmus)
    _, prof = run_cosim(cfg, built_fmus, profile=True)
    assert plain.step_profile is None
    assert np.array_equal(_bits(plain.values), _bits(prof.values))
    p = prof.step_profile
    assert p["steps"] == 20 and set(p["fmus"]) == {"plant", "sensors", "observer", "guidance", "controller"}
    for name, d in p["fmus"].items():
        assert d["doStep"] > 0 and d["get"] > 0 and d["set"] > 0, name
        assert d["calls"] >= 3 * 20           # one set, one doStep, at least one get per step
    parts = p["doStep_s"] + p["get_set_s"] + p["master_s"] + p["timer_s"]   # the timers' own cost apart
    assert parts == pytest.approx(p["step_s"], rel=1e-6)
    assert 0 < p["timer_s"] < 0.2 * p["step_s"]
    assert 0 < p["master_s"] < p["step_s"]


def test_benchmarks_smoke(built_fmus):
    from auvcosim.orchestrator.study.bench import TARGETS, format_table, run_benchmarks

    fmu_dir = next(iter(built_fmus.values())).parent
    res = run_benchmarks(repeats=1, duration=5.0, sweep_runs=2, sweep_duration=2.0, fmu_dir=fmu_dir,
                         reproduce=False, libcosim=pytest.importorskip("libcosimpy") is not None)
    for key in ("cosim_over_inprocess", "master_over_libcosim", "realtime_factor", "sweep_efficiency",
                "setup_per_fmu_s", "realtime_factor_6dof"):
        assert key in TARGETS
        assert isinstance(res[key], float) and math.isfinite(res[key]) and res[key] > 0, key
    assert res["cosim_over_inprocess_6dof"] > 0 and math.isfinite(res["cosim_over_inprocess_6dof"])
    # the start-ups a command and a sweep worker pay (fresh interpreters); the first run loads the FMUs' code
    assert "cli_startup_s" in TARGETS
    assert all(0 < res[k] < 60 for k in ("cli_startup_s", "worker_startup_s", "worker_first_run_s"))
    # the items above the floor add up to the figure that has the target, one wrapper per FMU
    items = res["above_floor_items_s"]
    assert set(items) == {f"wrapper_{n}" for n in res["step_breakdown"]["fmus"]} | {"get_set", "master"}
    assert res["above_floor_per_step_s"] == pytest.approx(sum(items.values()))
    for n in res["step_breakdown"]["fmus"]:
        m = res["model_per_step_s"][n]
        assert m["model_s"] >= 0 and m["doStep_s"] > 0 and m["n_doStep"] == 1 and m["model_calls"] >= 1, n
    su = res["setup"]
    assert su["n_fmus"] == 5 and su["setup_per_fmu_s"] == pytest.approx(
        (su["load_s"] + su["instantiate_s"] + su["initialise_s"]) / 5, rel=0.5)   # medians of each phase
    assert res["reproduce_seconds"] is None and any("reproduce" in n for n in res["notes"])
    assert res["machine"]["cpu_count"] >= 1 and res["machine"]["numpy"]
    sb = res["step_breakdown"]
    assert sb["steps"] == 10 and sb["step_s"] > 0
    # the dispatch floor: one set, one doStep and at least one get per FMU and step, each costing time
    assert res["fmi_calls_per_step"] >= 3 * len(sb["fmus"])
    assert all(res["fmi_floor"][k] > 0 for k in ("set_s", "doStep_s", "get_s", "instantiate_s"))
    assert res["cosim_over_inprocess_floor"] > 1.0
    text = format_table(res)
    for word in ("cosim_over_inprocess", "realtime_factor", "master", "plant", "CPUs", "wrapper_guidance",
                 "setup_per_fmu_s", "--scaling", "cli_startup_s", "a fresh sweep worker"):
        assert word in text
    import json

    json.dumps(res)            # JSON-able as it is


def test_scaling_figures_from_fresh_processes_and_a_dask_cluster(built_fmus):
    """The scaling machinery on tiny inputs: missions in fresh processes report steps and memory against
    what they record; the Dask sweep reports both clusters, start-up apart, and equal tables."""
    pytest.importorskip("distributed")
    from auvcosim.orchestrator.study.bench import bench_mission_lengths, bench_runs, study_cost

    fmu_dir = next(iter(built_fmus.values())).parent
    lengths = bench_mission_lengths(fmu_dir, (1.0, 3.0))
    assert [m["steps"] for m in lengths["missions"]] == [2, 6]
    for m in lengths["missions"]:
        assert m["recorded_bytes"] == (m["steps"] + 1) * 43 * 8       # time + 42 signals, float64
        assert m["peak_rss_bytes"] >= m["peak_rss_before_bytes"] > 0
    runs = bench_runs(fmu_dir, runs=3, workers=2, duration=1.0, runs_one=2)
    assert runs["dask"]["workers"] == 2 and len(runs["dask"]["per_worker"]) == 2
    assert runs["dask_one_worker"]["runs"] == 2
    assert runs["dask"]["cluster_start_s"] > 0 and runs["dask"]["worker_first_run_s"] > 0
    assert runs["peak_rss_per_worker_bytes"] > 0
    one, two = study_cost(100, 1, {"runs": runs}), study_cost(100, 2, {"runs": runs})
    assert one > two > 0
