"""The observer FMU's own behaviour through FMI (fmus/observer, models/observers.py).

* what it computes: for each ``method`` (0 nonlinear observer (10)-(11), 1 Kalman filter (12)-(17), 2 with
  the acceleration filter (25)) the estimate after each doStep is the models' step on the samples stored
  at the previous communication point, bit for bit, with every gain, covariance, lever arm and initial
  estimate given as parameters and on a grid of unequal steps (a one-sample predictor: no feedthrough);
* with exact measurements (no noise): of a vehicle at rest, every method converges to the truth from a
  wrong initial estimate; of a vehicle at constant velocity, the Kalman filter converges to the truth
  and the nonlinear observers keep the velocity bias the hold of the position samples causes, second
  order in the step (models/observers.py, "Consequences of the hold");
* its FMU state: the estimate, the Kalman covariance and the held samples travel with it.

Checks common to all FMUs are in test_all_fmus.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from auvcosim.fmus import references as refs
from auvcosim.models import observers as ob
from fmu_helpers import assert_bits_equal, check_state_restore, set_id, sets_of

INPUTS = ("x_m", "y_m", "psi_m", "r_m", "ax_m", "ay_m", "az_m")
ESTIMATE = ("u_hat", "v_hat", "x_hat", "y_hat")
N_STATE = (len(ob.OBSERVER_STATE_NAMES), len(ob.KALMAN_STATE_NAMES), len(ob.ACC_OBSERVER_STATE_NAMES))
METHODS = (0, 1, 2)
FAST = {f"K10[{i}]": 0.25 for i in (1, 2, 3)}     # error poles at -0.5 (double): settled within a minute
_K = ob.KalmanConfig()


def vec(name: str, values) -> dict:
    return {f"{name}[{i}]": float(v) for i, v in enumerate(values, 1)}


# every parameter away from its default, so each one has to reach the model
PARAMS = {**vec("K10", (0.01, 0.02, 0.03)), **vec("K20", (0.8, 0.9, 1.1)), "T": 8.0,
          **vec("K00", (0.05, 0.06, 0.07)), **vec("Q", 2.0 * np.diag(_K.Q_m)), **vec("R", 0.5 * np.diag(_K.R_m)),
          **vec("P0", 3.0 * np.diag(_K.P0_m)), "r_a_x": 0.3, "r_a_y": -0.1, "r_a_z": 0.05, "g": 9.8,
          "u_hat0": 0.4, "v_hat0": -0.1, "x_hat0": 2.0, "y_hat0": -1.0}


def model(method: int, p: dict):
    """(initial state, step(state, inputs row, h)) of models.observers for FMU parameters ``p``."""
    p = {**refs.parameter_defaults("observer"), **p}
    gains = ob.ObserverGains(K10=tuple(p[f"K10[{i}]"] for i in (1, 2, 3)), K20=tuple(p[f"K20[{i}]"] for i in (1, 2, 3)),
                             T=p["T"], K00=tuple(p[f"K00[{i}]"] for i in (1, 2, 3)))
    kalman = ob.KalmanConfig(Q=tuple(p[f"Q[{i}]"] for i in range(1, 7)), R=tuple(p[f"R[{i}]"] for i in (1, 2, 3)),
                             P0=tuple(p[f"P0[{i}]"] for i in range(1, 7)))
    v0, x0 = (p["u_hat0"], p["v_hat0"], 0.0), (p["x_hat0"], p["y_hat0"], 0.0)
    first = (ob.observer_initial_state(v0, x0), ob.kalman_initial_state(v0, x0, kalman),
             ob.acc_observer_initial_state(v0, x0))[method]
    r_a = (p["r_a_x"], p["r_a_y"], p["r_a_z"])

    def step(st, row, h):
        x_m, y_m, psi, r, ax, ay, az = row
        q, omega, pos = (0.0, 0.0, psi), (0.0, 0.0, r), (x_m, y_m, 0.0)
        if method == 2:
            return ob.acc_observer_step(st, pos, q, omega, h, gains)
        a_c = ob.acceleration_correction(q, omega, (0.0, 0.0, 0.0), r_a, p["g"])
        args = (st, pos, q, omega, (ax, ay, az), a_c, h)
        return ob.kalman_step(*args, kalman) if method == 1 else ob.observer_step(*args, gains)

    return first, step


def fmu_run(fmu_dirs, fmi_instance, method, params, rows, steps, name="inst"):
    """(estimates, states): after initialisation with rows[0] and after each doStep of size steps[k],
    row k + 1 set before it (it is sampled at the end of that step and used by the next)."""
    inst = fmi_instance(fmu_dirs["observer"], name, method=method, **params, **dict(zip(INPUTS, rows[0])))
    xi = [f"xi[{i}]" for i in range(1, N_STATE[method] + 1)]
    est, states = [inst.get(*ESTIMATE)], [inst.get(*xi)]
    for k, h in enumerate(steps):
        inst.set(**dict(zip(INPUTS, rows[k + 1])))
        inst.step(h)
        est.append(inst.get(*ESTIMATE))
        states.append(inst.get(*xi))
    assert inst.errors() == []
    return np.array(est, dtype=float), np.array(states, dtype=float)


def measurements(times, x0=10.0, y0=-3.0, psi=0.7, u=0.0, v=0.0, g=ob.G_DEFAULT) -> np.ndarray:
    """Exact measurements of a vehicle at constant heading psi and body velocity (u, v) (no rotation, no
    acceleration: the accelerometer reads g1 = (0, 0, -g))."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([(x0 + (c * u - s * v) * t, y0 + (s * u + c * v) * t, psi, 0.0, 0.0, 0.0, -g) for t in times])


# -- what it computes, and when ---------------------------------------------------------------------------

@pytest.mark.parametrize("method", METHODS)
def test_each_method_is_the_models_step_on_unequal_steps(fmu_dirs, fmi_instance, method):
    steps = [0.5, 0.25, 0.3, 1.0, 0.1, 0.5, 0.75, 0.2] * 5
    t = np.concatenate(([0.0], np.cumsum(steps)))
    rng = np.random.default_rng(3)
    rows = np.column_stack([5.0 + 1.2 * t, -2.0 + 0.4 * t + 0.5 * np.sin(0.1 * t), 0.3 + 0.02 * t,
                            0.02 + 0.001 * rng.normal(size=t.size), 0.01 * rng.normal(size=t.size),
                            0.01 * rng.normal(size=t.size), -9.8 + 0.01 * rng.normal(size=t.size)])
    est, states = fmu_run(fmu_dirs, fmi_instance, method, PARAMS, rows, steps)
    st, step = model(method, PARAMS)
    want = [st]
    for k, h in enumerate(steps):
        st = step(st, rows[k], h)          # the step from t_k uses the samples stored at t_k
        want.append(st)
    want = np.array(want)
    assert_bits_equal(states, want, f"observer method {method}: state")
    assert_bits_equal(est, want[:, [0, 1, 3, 4]], f"observer method {method}: estimate")


def test_the_estimate_does_not_feed_through(fmu_dirs, fmi_instance):
    """Inputs set before a doStep are only sampled at its end: they cannot change the output of that step."""
    rows = measurements(np.arange(3) * 0.5, u=1.0)
    a, _ = fmu_run(fmu_dirs, fmi_instance, 0, FAST, rows, [0.5, 0.5], "a")
    moved = rows.copy()
    moved[1, :2] += 50.0                     # sampled at t_1, used by the step from t_1 on
    b, _ = fmu_run(fmu_dirs, fmi_instance, 0, FAST, moved, [0.5, 0.5], "b")
    assert_bits_equal(b[:2], a[:2], "up to t_1")
    assert np.all(b[2] != a[2])


# -- exact measurements ------------------------------------------------------------------------------------

@pytest.mark.parametrize("method", METHODS)
def test_at_rest_every_method_converges_to_the_truth(fmu_dirs, fmi_instance, method):
    """Estimate 5 m and 0.5 m/s off; exact measurements of a vehicle at rest: after 120 s the error is
    below 1e-6 (the error obeys the stable error dynamics exactly, models/observers.py)."""
    rows = measurements(np.arange(241) * 0.5)
    start = {**FAST, "u_hat0": 0.5, "v_hat0": -0.3, "x_hat0": 15.0, "y_hat0": -8.0}
    est, _ = fmu_run(fmu_dirs, fmi_instance, method, start, rows, [0.5] * 240)
    assert np.max(np.abs(est[0] - [0.0, 0.0, 10.0, -3.0])) >= 0.5
    assert np.max(np.abs(est[-1] - [0.0, 0.0, 10.0, -3.0])) < 1e-6


def test_at_constant_velocity_the_kalman_filter_converges_to_the_truth(fmu_dirs, fmi_instance):
    """Its prediction model is exact for a constant velocity, so the held samples cost nothing."""
    u, v, h = 1.5, 0.2, 0.5
    t = np.arange(241) * h
    rows = measurements(t, u=u, v=v)
    est, _ = fmu_run(fmu_dirs, fmi_instance, 1, {}, rows, [h] * 240)
    assert np.max(np.abs(est[-1] - [u, v, rows[-1, 0], rows[-1, 1]])) < 1e-6


@pytest.mark.parametrize("method", (0, 2))
def test_at_constant_velocity_the_nonlinear_observers_keep_a_bias_second_order_in_the_step(fmu_dirs, fmi_instance,
                                                                                          method):
    """The position samples are held over each step: the settled velocity error is below K10 h^2 |v| and
    falls by 4 when h is halved (0.5 s -> 0.25 s); the position lags by about |v| h / 2 ... h."""
    u, v, duration = 1.5, 0.2, 100.0
    speed = math.hypot(u, v)
    bias = {}
    for h in (0.5, 0.25):
        n = int(duration / h)
        rows = measurements(np.arange(n + 1) * h, u=u, v=v)
        est, _ = fmu_run(fmu_dirs, fmi_instance, method, FAST, rows, [h] * n, f"h{h}")
        bias[h] = est[-1, :2] - (u, v)
        lag = math.hypot(*(est[-1, 2:] - rows[-1, :2]))
        assert speed * h / 2 <= lag <= speed * h
        assert 0.0 < np.linalg.norm(bias[h]) < FAST["K10[1]"] * h * h * speed
    ratio = np.linalg.norm(bias[0.5]) / np.linalg.norm(bias[0.25])
    assert 3.8 < ratio < 4.2, ratio


# -- FMU state ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("ref", sets_of("observer"), ids=set_id)
def test_fmu_state_restore_continues_bit_identically(fmu_dirs, fmi_instance, ref):
    check_state_restore(fmu_dirs, fmi_instance, ref)
