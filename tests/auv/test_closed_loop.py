"""The in-process closed loop: the baseline the co-simulation must equal later."""
import math

import numpy as np
import pytest

from auvcosim.models import controllers as ctl
from auvcosim.models import sensors as sn
from auvcosim.orchestrator.cli import main
from auvcosim.orchestrator.auv.closed_loop import run_closed_loop, run_four_cases
from auvcosim.orchestrator.auv.mission import ControllerCase, MissionConfig

SHORT = MissionConfig(duration=100.0)


def test_runs_are_bit_identical():
    cfg = SHORT.with_case(ControllerCase.ASB_ADAPTIVE, sensors=sn.SensorConfig(seed=3))
    a, b = run_closed_loop(cfg), run_closed_loop(cfg)
    for name in a.signals:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_timing_integer_counter_and_sample_count():
    res = run_closed_loop(SHORT)
    assert len(res["t"]) == 201
    np.testing.assert_array_equal(res["t"], np.arange(201) * 0.5)


def test_controller_sees_the_measurement_of_the_same_instant():
    """tau_k is the controller's output for the desired and measured values recorded at t_k."""
    cfg = SHORT.with_case(ControllerCase.DCAL_ADAPTIVE, sensors=sn.SensorConfig(seed=1))
    res = run_closed_loop(cfg)
    for k in (0, 1, 57, 200):
        desired = [res[n][k] for n in ctl.DESIRED_NAMES]
        measured = [res[n][k] for n in ("psi_m", "u_m", "v_m", "r_m")]
        theta = np.array([res[n][k] for n in ctl.STATE_NAMES])
        theta_next, tau, _ = ctl.controller_step(theta, desired, measured, 0.5, cfg.controller)
        np.testing.assert_array_equal(tau, [res["tau_X"][k], res["tau_Y"][k], res["tau_N"][k]])
        if k < 200:
            np.testing.assert_array_equal(theta_next, [res[n][k + 1] for n in ctl.STATE_NAMES])


def test_noise_bounded_around_truth():
    res = run_closed_loop(SHORT.with_case(ControllerCase.DCAL_PERFECT, sensors=sn.PAPER_NOISE))
    assert np.max(np.abs(res["u_m"] - res["u"])) <= 0.1
    assert np.max(np.abs(res["psi_m"] - res["psi"])) <= math.radians(1.0)
    assert np.max(np.abs(res["u_m"] - res["u"])) > 0.05   # noise really is there
    np.testing.assert_array_equal(res["x_m"], res["x"])    # no position noise in the controller study


def test_four_cases_noise_free_paper_claims():
    """Section 4.3.1: perfect-model laws beat their adaptive counterparts on J_uv, J_r, J_psi."""
    res = run_four_cases(MissionConfig())
    for law in ("ASB", "DCAL"):
        ad, pf = res[ControllerCase[f"{law}_ADAPTIVE"]].indices, res[ControllerCase[f"{law}_PERFECT"]].indices
        for j in ("J_uv", "J_r", "J_psi"):
            assert pf[j] < ad[j], (law, j, pf[j], ad[j])
    for r in res.values():
        assert all(np.isfinite(v) for v in r.indices.values())
        assert r["wp_index"][-1] >= 3  # the mission really follows the way-points


def test_cli_mission_prints_indices(capsys, tmp_path):
    out = tmp_path / "j.json"
    assert main(["mission", "--case", "dcal_perfect", "--duration", "50", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "DCAL perfect" in text and "J_uv" in text
    import json
    data = json.loads(out.read_text())
    assert set(data["dcal_perfect"]) >= {"J_uv", "J_r", "J_psi", "J_tau"}


def test_cli_bad_input_is_a_clear_error(capsys):
    assert main(["mission", "--noise", "--seed", "-1"]) == 2
    assert "--seed: -1 must be an integer" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["nonlinear", "kalman"])  # acc-filter (25): see issue note, diverges in the loop
def test_observer_in_the_loop_estimates_velocity(kind):
    """DCAL with u^, v^ from noisy positions (+-1 m) and accelerations instead of measured u, v."""
    noise = sn.SensorConfig(bound_x=1.0, bound_y=1.0, seed=5)
    res = run_closed_loop(SHORT.with_case(ControllerCase.DCAL_ADAPTIVE, sensors=noise, observer=kind,
                                         use_observer=True))
    err = np.hypot(res["u_hat"] - res["u"], res["v_hat"] - res["v"])[40:]
    meas_err = np.hypot(res["u_m"] - res["u"], res["v_m"] - res["v"])[40:]
    assert np.sqrt(np.mean(err ** 2)) < 0.5 * np.sqrt(np.mean(meas_err ** 2))
    assert np.all(np.isfinite(list(res.indices.values())))


def test_observer_not_used_leaves_the_loop_unchanged():
    """The observer block always runs (it is recorded); only use_observer puts it in the loop."""
    a = run_closed_loop(SHORT.with_case(ControllerCase.ASB_ADAPTIVE, observer="kalman"))
    b = run_closed_loop(SHORT.with_case(ControllerCase.ASB_ADAPTIVE, observer="nonlinear"))
    np.testing.assert_array_equal(a["tau_N"], b["tau_N"])
    assert not np.array_equal(a["u_hat"], b["u_hat"])
