"""Properties of the way-point guidance and reference models, section 4.3, eqs. (36)-(43)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auvcosim.models.errors import ParameterError
from auvcosim.models.guidance import (
    GUIDANCE_OUTPUT_NAMES,
    GUIDANCE_STATE_NAMES,
    GuidanceOutputs,
    GuidanceParameters,
    desired_from_state,
    discrete_matrices,
    propagation_rows,
    guidance_step,
    initial_guidance_state,
    los_heading,
)
from auvcosim.models.kinematics import wrap_angle

H = 0.5  # paper's sample period [s]


def params(waypoints=((0.0, 0.0), (1000.0, 0.0)), **kw) -> GuidanceParameters:
    base = dict(u_c=1.0, v_c=0.0, rho0=10.0)
    base.update(kw)
    return GuidanceParameters(waypoints=waypoints, **base)


def filter_state(u_f, u_d, v_f, v_d, psi_f, psi_d, r_d, wp_index=0.0, finished=0.0, hold=0.0):
    return np.array([u_f, u_d, v_f, v_d, psi_f, psi_d, r_d, wp_index, finished, hold], dtype=float)


def chain_rhs(z, w, p: GuidanceParameters) -> np.ndarray:
    """(36)-(41) written out directly from the paper, independent of the module's matrices."""
    u_f, u_d, v_f, v_d, psi_f, psi_d, r_d = z
    u_c, v_c, psi_c = w
    return np.array([
        (u_c - u_f) / p.T_f,                                               # (39)
        (u_f - u_d) / p.T,                                                 # (37)
        (v_c - v_f) / p.T_f,                                               # (40)
        (v_f - v_d) / p.T,                                                 # (38)
        (psi_c - psi_f) / p.T_f,                                           # (41)
        r_d,
        p.w_n ** 2 * psi_f - 2 * p.zeta * p.w_n * r_d - p.w_n ** 2 * psi_d,  # (36)
    ])


def rk4(z, w, p, h, n):
    dt = h / n
    z = np.array(z, dtype=float)
    for _ in range(n):
        k1 = chain_rhs(z, w, p)
        k2 = chain_rhs(z + 0.5 * dt * k1, w, p)
        k3 = chain_rhs(z + 0.5 * dt * k2, w, p)
        k4 = chain_rhs(z + dt * k3, w, p)
        z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return z


# ------------------------------------------------------------------------------------------
# Layout and parameters
# ------------------------------------------------------------------------------------------
def test_layouts_are_consistent():
    assert len(GUIDANCE_STATE_NAMES) == 10 == len(set(GUIDANCE_STATE_NAMES))
    assert GuidanceOutputs._fields == GUIDANCE_OUTPUT_NAMES
    p = params()
    s = initial_guidance_state(p, 0.3, 0.7, -0.1, 500.0, 3.0)
    assert s.shape == (len(GUIDANCE_STATE_NAMES),) and s.dtype == float
    _, out = guidance_step(s, 500.0, 3.0, H, p)
    assert np.array(out, dtype=float).shape == (len(GUIDANCE_OUTPUT_NAMES),)


def test_paper_defaults():
    p = params()
    assert (p.zeta, p.w_n, p.T, p.T_f) == (1.0, 0.1, 10.0, 10.0)


def test_bad_parameters_name_every_field():
    with pytest.raises(ParameterError) as e:
        GuidanceParameters(waypoints=[[0.0, float("nan")]], u_c=float("nan"), v_c=float("inf"), rho0=-1.0,
                           zeta=0.0, w_n=-0.1, T=0.0, T_f=-3.0)
    problems = e.value.problems
    text = str(e.value)
    for name in ("waypoints", "u_c", "v_c", "rho0", "zeta", "w_n", "T", "T_f"):
        assert any(p.startswith(name + " ") for p in problems), (name, problems)
        assert name in text
    assert any("1 row" in p for p in problems) and any("not finite" in p and "waypoints" in p for p in problems)


@pytest.mark.parametrize("kw, field", [
    (dict(waypoints=[[0.0, 0.0]]), "waypoints"),                         # one row
    (dict(waypoints=[[0.0, 0.0], [1.0, float("nan")]]), "waypoints"),   # NaN
    (dict(waypoints=[[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]]), "waypoints"),  # wrong shape
    (dict(waypoints=[[0.0, 0.0], [1.0]]), "waypoints"),                 # ragged
    (dict(rho0=-1.0), "rho0"),
    (dict(rho0=0.0), "rho0"),
    (dict(T_f=float("nan")), "T_f"),
])
def test_single_bad_parameter(kw, field):
    with pytest.raises(ParameterError) as e:
        params(**kw)
    assert len(e.value.problems) == 1 and e.value.problems[0].startswith(field)


def test_parameters_frozen_hashable_and_normalised():
    a = params(waypoints=np.array([[0, 0], [10, 5]]))
    b = params(waypoints=[(0.0, 0.0), (10.0, 5.0)])
    assert a == b and hash(a) == hash(b)
    assert a.waypoints == ((0.0, 0.0), (10.0, 5.0)) and a.n_waypoints == 2
    assert not a.waypoint_array.flags.writeable
    with pytest.raises(AttributeError):
        a.rho0 = 3.0  # type: ignore[misc]


# ------------------------------------------------------------------------------------------
# LOS (42)
# ------------------------------------------------------------------------------------------
QUADRANTS = [  # (dx north, dy east) -> LOS angle
    ((1.0, 0.0), 0.0),
    ((1.0, 1.0), math.pi / 4),
    ((0.0, 1.0), math.pi / 2),
    ((-1.0, 1.0), 3 * math.pi / 4),
    ((-1.0, 0.0), math.pi),
    ((-1.0, -1.0), -3 * math.pi / 4),
    ((0.0, -1.0), -math.pi / 2),
    ((1.0, -1.0), -math.pi / 4),
    ((1.0, math.sqrt(3.0)), math.pi / 3),
    ((-math.sqrt(3.0), -1.0), -5 * math.pi / 6),
]


@pytest.mark.parametrize("d, expected", QUADRANTS)
def test_los_quadrant(d, expected):
    x, y = 3.0, -7.0
    xk, yk = x + 50.0 * d[0], y + 50.0 * d[1]
    assert los_heading(xk, yk, x, y) == pytest.approx(expected, abs=1e-14)
    p = params(waypoints=((xk, yk), (xk + 1000.0, yk)), rho0=1.0)
    s = initial_guidance_state(p, expected, 1.0, 0.0, x, y)
    _, out = guidance_step(s, x, y, H, p)
    assert out.wp_index == 0 and not out.finished
    assert out.psi_c == pytest.approx(expected, abs=1e-14)
    assert out.psi_c_cont == out.psi_c  # filter already at the command: no unwrapping needed


def test_psi_c_cont_is_within_pi_of_psi_f_and_congruent_to_psi_c():
    rng = np.random.default_rng(1)
    p = params(waypoints=((0.0, 0.0), (1.0, 1.0)), rho0=0.01)
    for _ in range(200):
        psi_f = rng.uniform(-30.0, 30.0)
        x, y = rng.uniform(-100, 100, size=2)
        s = filter_state(1, 1, 0, 0, psi_f, psi_f, 0.0)
        _, out = guidance_step(s, x, y, H, p)
        assert abs(out.psi_c_cont - psi_f) <= math.pi + 1e-12
        assert abs(wrap_angle(out.psi_c_cont - out.psi_c)) < 1e-12


# ------------------------------------------------------------------------------------------
# Circle of acceptance (43) and switching
# ------------------------------------------------------------------------------------------
def test_switching_exactly_on_entering_the_circle():
    rho0 = 10.0
    p = params(waypoints=((100.0, 0.0), (100.0, 100.0), (0.0, 100.0)), rho0=rho0)
    s = initial_guidance_state(p, 0.0, 1.0, 0.0, 0.0, 0.0)
    assert s[7] == 0.0
    # just outside, on the boundary (eq. (43) is "<="), just inside
    for x, expected in ((90.0 - 1e-9, 0), (89.0, 0), (90.0, 1), (95.0, 1)):
        _, out = guidance_step(s, x, 0.0, H, p)
        assert out.wp_index == expected, x
    # on the switching sample, psi_c already points at the new way-point
    _, out = guidance_step(s, 90.0, 0.0, H, p)
    assert out.psi_c == pytest.approx(math.atan2(100.0, 10.0), abs=1e-15)
    # approach from an oblique direction: the 2-D distance matters, not a coordinate
    a = 2.3
    for scale, expected in ((1.0 + 1e-9, 0), (1.0 - 1e-9, 1)):
        x, y = 100.0 + rho0 * scale * math.cos(a), rho0 * scale * math.sin(a)
        _, out = guidance_step(s, x, y, H, p)
        assert out.wp_index == expected


def test_switch_sample_along_a_track_is_the_first_inside_the_circle():
    rho0 = 7.5
    wp = np.array([(60.0, 40.0), (0.0, 80.0), (-50.0, -10.0)])
    p = params(waypoints=wp, rho0=rho0)
    # straight line through way-point 0, sampled every 0.37 m
    xs = np.linspace(0.0, 120.0, 325)
    ys = xs * (40.0 / 60.0) + 0.3
    s = initial_guidance_state(p, 0.0, 1.0, 0.0, xs[0], ys[0])
    idx = []
    for x, y in zip(xs, ys):
        s, out = guidance_step(s, x, y, H, p)
        idx.append(out.wp_index)
    idx = np.array(idx)
    inside = (wp[0, 0] - xs) ** 2 + (wp[0, 1] - ys) ** 2 <= rho0 ** 2
    first_inside = int(np.argmax(inside))
    assert inside.any() and not inside[0]
    assert np.all(idx[:first_inside] == 0) and np.all(idx[first_inside:] == 1)


def test_several_waypoints_inside_the_circle_are_accepted_in_one_sample():
    p = params(waypoints=((0.0, 0.0), (3.0, 0.0), (5.0, 0.0), (500.0, 0.0)), rho0=10.0)
    s = initial_guidance_state(p, 0.0, 1.0, 0.0, 0.0, 0.0)
    assert s[7] == 3.0 and s[8] == 0.0


def test_first_waypoint_at_start_is_accepted_in_initial_state():
    p = params(waypoints=((0.0, 0.0), (100.0, 100.0)), rho0=5.0)
    s = initial_guidance_state(p, 0.0, 1.0, 0.0, 1.0, -1.0)
    assert s[7] == 1.0 and s[8] == 0.0
    _, out = guidance_step(s, 1.0, -1.0, H, p)
    assert out.psi_c == pytest.approx(math.atan2(101.0, 99.0), abs=1e-15)


# ------------------------------------------------------------------------------------------
# After the last way-point
# ------------------------------------------------------------------------------------------
def test_after_last_waypoint_heading_is_held_and_finished_is_latched():
    p = params(waypoints=((0.0, 0.0), (0.0, 50.0)), rho0=5.0, u_c=1.5)
    s = initial_guidance_state(p, 0.2, 1.0, 0.0, 0.0, 0.0)
    # approach the last way-point on a slight diagonal
    s, out_prev = guidance_step(s, -8.0, 40.0, H, p)
    assert out_prev.wp_index == 1 and not out_prev.finished
    s, out = guidance_step(s, -3.0, 47.0, H, p)          # inside: last way-point accepted
    assert out.finished and out.wp_index == 2 == p.n_waypoints
    assert out.psi_c_cont == out_prev.psi_c_cont         # held: last commanded heading
    assert out.psi_c == pytest.approx(out_prev.psi_c, abs=1e-15)
    psi_hold = out_prev.psi_c_cont
    us = []
    for x, y in [(0.0, 100.0), (-300.0, -300.0), (1e4, 1e4), (0.0, 50.0)] * 100:  # anywhere: no effect
        s, out = guidance_step(s, x, y, H, p)
        assert out.finished and out.wp_index == 2
        assert out.psi_c_cont == psi_hold
        us.append(out.u_d)
    # filters keep running towards the held commands
    assert out.psi_d == pytest.approx(psi_hold, abs=1e-6)
    assert us[-1] == pytest.approx(p.u_c, abs=1e-6)


def test_start_inside_every_circle_finishes_at_once_holding_initial_heading():
    p = params(waypoints=((0.0, 0.0), (1.0, 1.0)), rho0=5.0)
    psi0 = 2.9
    s = initial_guidance_state(p, psi0, 1.0, 0.0, 0.5, 0.5)
    assert s[8] == 1.0 and s[7] == 2.0
    for _ in range(50):
        s, out = guidance_step(s, 0.5, 0.5, H, p)
        assert out.finished and out.psi_c_cont == psi0 and out.psi_d == pytest.approx(psi0, abs=1e-12)


# ------------------------------------------------------------------------------------------
# Reference model step responses
# ------------------------------------------------------------------------------------------
def heading_step_response(psi0, target, zeta=1.0, n=400, h=H):
    """psi_d, psi_c for a stationary vehicle whose LOS angle is ``target`` (far way-point)."""
    p = params(waypoints=((1e6 * math.cos(target), 1e6 * math.sin(target)), (0.0, 0.0)), zeta=zeta)
    s = initial_guidance_state(p, psi0, 1.0, 0.0, 0.0, 0.0)
    psi_d, r_d, psi_c = [], [], []
    for _ in range(n + 1):
        s, out = guidance_step(s, 0.0, 0.0, h, p)
        psi_d.append(out.psi_d)
        r_d.append(out.r_d)
        psi_c.append(out.psi_c_cont)
    return np.array(psi_d), np.array(r_d), np.array(psi_c)


@pytest.mark.parametrize("psi0, target", [(0.0, 1.0), (0.5, -2.5), (-3.0, 3.0), (2.0, 2.9)])
def test_heading_step_response_critically_damped_no_overshoot(psi0, target):
    psi_d, r_d, psi_c = heading_step_response(psi0, target)
    c = psi_c[0]
    assert np.all(psi_c == c)                             # constant command
    assert abs(c - psi0) <= math.pi                       # short way round
    sgn = math.copysign(1.0, c - psi0)
    assert np.all(sgn * np.diff(psi_d) >= 0.0)            # monotone
    assert np.all(sgn * r_d >= 0.0)
    assert np.all(sgn * (c - psi_d) >= 0.0)               # never beyond the command
    # three real poles at -0.1 rad/s: residual |c - psi0| e^{-s}(1 + s + s^2/2), s = 20 at t = 200 s
    s_ = 0.1 * 200.0
    bound = abs(c - psi0) * math.exp(-s_) * (1 + s_ + s_ ** 2 / 2)
    assert abs(psi_d[-1] - c) <= 1.01 * bound and abs(psi_d[-1] - c) < 1e-6 * abs(c - psi0)
    assert abs(psi_d[40] - c) > 0.1 * abs(c - psi0)        # ... but not instantly (t = 20 s)


def test_underdamped_reference_model_does_overshoot():
    """The no-overshoot property is a consequence of zeta = 1, not of the test: zeta = 0.3 overshoots."""
    psi_d, _, psi_c = heading_step_response(0.0, 1.0, zeta=0.3)
    assert psi_d.max() > psi_c[0] + 0.05


def test_speed_step_response_monotone_to_command():
    p = params(u_c=1.8, v_c=-0.4)
    s = initial_guidance_state(p, 0.0, 0.2, 0.3, 0.0, 0.0)
    u, v = [], []
    for _ in range(401):
        s, out = guidance_step(s, 0.0, 0.0, H, p)
        u.append(out.u_d)
        v.append(out.v_d)
        assert out.udot_d >= 0.0 and out.vdot_d <= 0.0
    u, v = np.array(u), np.array(v)
    assert u[0] == 0.2 and v[0] == 0.3                   # starts at the vehicle's speed
    assert np.all(np.diff(u) >= 0.0) and np.all(u <= 1.8)
    assert np.all(np.diff(v) <= 0.0) and np.all(v >= -0.4)
    # repeated pole at -1/10: residual (1 + t/T) e^{-t/T}, t = 200 s
    assert abs(u[-1] - 1.8) <= 1.6 * 21 * math.exp(-20) * 1.01
    assert abs(v[-1] + 0.4) <= 0.7 * 21 * math.exp(-20) * 1.01


# ------------------------------------------------------------------------------------------
# Exact discretisation
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("zeta, w_n, T, T_f, h", [
    (1.0, 0.1, 10.0, 10.0, 0.5),   # paper, repeated poles
    (0.7, 0.3, 4.0, 7.0, 0.5),
    (1.5, 0.05, 20.0, 3.0, 1.3),
    (1.0, 0.1, 10.0, 10.0, 0.01),
])
def test_discrete_propagation_matches_fine_rk4(zeta, w_n, T, T_f, h):
    rng = np.random.default_rng(7)
    p = params(zeta=zeta, w_n=w_n, T=T, T_f=T_f, u_c=1.2, v_c=-0.3)
    # stationary vehicle with a distant way-point: LOS constant; inputs change between steps via psi_f
    z = rng.normal(size=7)
    s = filter_state(*z)
    ref = z.copy()
    for k in range(12):
        x, y = rng.uniform(-50, 50, size=2)               # a different LOS angle every sample
        s, out = guidance_step(s, x, y, h, p)
        ref = rk4(ref, (p.u_c, p.v_c, out.psi_c_cont), p, h, 400)
        np.testing.assert_allclose(s[:7], ref, rtol=0, atol=1e-10 * max(1.0, np.abs(ref).max()))


@pytest.mark.parametrize("T, T_f", [(10.0, 10.0), (10.0, 4.0), (3.0, 12.0)])
def test_speed_chain_matches_closed_form(T, T_f):
    p = params(T=T, T_f=T_f, u_c=1.3, v_c=0.0)
    uf0, ud0, uc = 0.1, -0.4, 1.3
    s = filter_state(uf0, ud0, 0, 0, 0, 0, 0)
    a = uf0 - uc
    for k in range(1, 301):
        s, _ = guidance_step(s, 0.0, 0.0, H, p)
        t = k * H
        uf = uc + a * math.exp(-t / T_f)
        if T == T_f:
            ud = uc + (ud0 - uc) * math.exp(-t / T) + a * (t / T) * math.exp(-t / T)
        else:
            b = a * T_f / (T_f - T)
            ud = uc + b * math.exp(-t / T_f) + (ud0 - uc - b) * math.exp(-t / T)
        assert abs(s[0] - uf) < 1e-12 and abs(s[1] - ud) < 1e-12


def test_heading_chain_matches_closed_form_paper_tuning():
    """zeta = 1, w_n = 1/T_f: triple pole at -a, a = 0.1; from rest at 0, step c: 1 - e^{-at}(1 + at + (at)^2/2)."""
    c = 0.8
    a = 0.1
    s = filter_state(1, 1, 0, 0, 0.0, 0.0, 0.0)
    wp_far = (1e7 * math.cos(c), 1e7 * math.sin(c))
    p = params(waypoints=(wp_far, (0.0, 0.0)))
    c = math.atan2(wp_far[1], wp_far[0])
    for k in range(1, 401):
        s, _ = guidance_step(s, 0.0, 0.0, H, p)
        at = a * k * H
        expected = c * (1.0 - math.exp(-at) * (1.0 + at + at * at / 2.0))
        rate = c * a * math.exp(-at) * at * at / 2.0
        assert abs(s[5] - expected) < 1e-13 and abs(s[6] - rate) < 1e-13


def test_many_small_steps_equal_one_large_step():
    p = params(zeta=0.8, w_n=0.2, T=6.0, T_f=9.0)
    z0 = filter_state(0.2, -0.1, 0.4, 0.0, 1.0, -0.5, 0.03)
    s = z0.copy()
    for _ in range(40):
        s, _ = guidance_step(s, 0.0, 0.0, 0.25, p)       # psi_c = atan2(0, 1000) = 0 throughout
    big, _ = guidance_step(z0, 0.0, 0.0, 10.0, p)
    np.testing.assert_allclose(s[:7], big[:7], rtol=0, atol=1e-13)


def test_derivative_outputs_match_finite_differences():
    p = params(zeta=0.9, w_n=0.15, T=8.0, T_f=5.0, u_c=1.0, v_c=0.2)
    s = filter_state(0.9, 0.3, -0.2, 0.1, 0.7, -0.4, 0.05)
    d = 1e-5
    s1, out = guidance_step(s, 0.0, 0.0, d, p)
    _, out1 = guidance_step(s1, 0.0, 0.0, d, p)
    # forward differences are O(d) accurate; derivatives are O(0.1)
    assert (s1[1] - s[1]) / d == pytest.approx(out.udot_d, abs=1e-6)
    assert (s1[3] - s[3]) / d == pytest.approx(out.vdot_d, abs=1e-6)
    assert (s1[5] - s[5]) / d == pytest.approx(out.r_d, abs=1e-6)
    assert (s1[6] - s[6]) / d == pytest.approx(out.rdot_d, abs=1e-6)
    assert out.udot_d == pytest.approx((0.9 - 0.3) / 8.0, abs=1e-15)
    assert out1.u_d == s1[1] and out1.psi_d == s1[5]
    # desired_from_state reproduces the outputs of the step that follows
    assert desired_from_state(s1, p) == tuple(out1)[:7]


def test_reference_outputs_have_no_feedthrough_from_position():
    p = params(waypoints=((0.0, 0.0), (100.0, 0.0), (0.0, 100.0)), rho0=5.0)
    s = filter_state(0.9, 0.3, -0.2, 0.1, 0.7, -0.4, 0.05, wp_index=1.0, hold=0.7)
    outs = [guidance_step(s, x, y, H, p)[1] for x, y in ((0.0, 0.0), (99.0, 0.0), (-40.0, 70.0))]
    assert len({o.wp_index for o in outs}) == 2                      # the measurement does matter ...
    assert all(tuple(o)[:7] == tuple(outs[0])[:7] for o in outs)     # ... but not to the references


def test_discrete_matrices_are_cached_and_read_only():
    a = discrete_matrices(0.5, 1.0, 0.1, 10.0, 10.0)
    b = discrete_matrices(0.5, 1.0, 0.1, 10.0, 10.0)
    assert a[0] is b[0] and a[1] is b[1]
    assert not a[0].flags.writeable and not a[1].flags.writeable
    # DC gain of each chain is one: steady state equals the input
    Phi, Gam = a
    w = np.array([1.3, -0.2, 2.0])
    z_ss = np.linalg.solve(np.eye(7) - Phi, Gam @ w)
    np.testing.assert_allclose(z_ss, [1.3, 1.3, -0.2, -0.2, 2.0, 2.0, 0.0], atol=1e-12)


# ------------------------------------------------------------------------------------------
# No 2 pi jumps
# ------------------------------------------------------------------------------------------
def test_los_jitter_across_pi_gives_no_jump():
    """Way-point due south, vehicle jittering east/west of the line: atan2 flips between +-pi."""
    p = params(waypoints=((-1000.0, 0.0), (-2000.0, 0.0)))
    s = initial_guidance_state(p, math.pi - 0.02, 1.0, 0.0, 0.0, 0.0)
    psi_c, psi_cc, psi_d = [], [], []
    for k in range(200):
        y = 0.5 if k % 2 else -0.5
        s, out = guidance_step(s, 0.0, y, H, p)
        psi_c.append(out.psi_c)
        psi_cc.append(out.psi_c_cont)
        psi_d.append(out.psi_d)
    assert np.abs(np.diff(psi_c)).max() > 6.0            # the raw LOS angle does jump by ~2 pi
    assert np.abs(np.diff(psi_cc)).max() < 2e-3          # the command fed to the filters does not
    assert np.abs(np.diff(psi_d)).max() < 1e-3
    assert np.all(np.abs(np.array(psi_cc) - math.pi) < 1e-3)


def test_laps_around_a_square_give_continuous_heading():
    """Kinematic vehicle following psi_d at u_d: two laps of a square, N -> E -> S -> W (clockwise seen from above)."""
    side = 400.0
    corners = [(side, 0.0), (side, side), (0.0, side), (0.0, 0.0)]
    laps = 2
    p = params(waypoints=tuple(corners * laps), rho0=20.0, u_c=1.5)
    x, y, psi = 0.0, 0.0, 0.0
    s = initial_guidance_state(p, psi, 1.5, 0.0, x, y)
    rec = []
    for k in range(int(laps * 4 * side / 1.5 / H * 1.3)):
        s_new, out = guidance_step(s, x, y, H, p)
        rec.append((out.psi_d, out.psi_c, out.psi_c_cont, s[4], out.wp_index, out.finished))
        s = s_new
        x += H * out.u_d * math.cos(out.psi_d)          # perfect heading and speed tracking
        y += H * out.u_d * math.sin(out.psi_d)
        if out.finished:
            break
    psi_d, psi_c, psi_cc, psi_f, idx, fin = (np.array(c) for c in zip(*rec))
    assert fin[-1] and idx[-1] == len(p.waypoints)
    assert np.abs(np.diff(psi_c)).max() > 6.0            # LOS crossed +-pi with a 2 pi jump ...
    assert np.abs(np.diff(psi_d)).max() < 0.1            # ... psi_d never jumps
    no_switch = np.diff(idx) == 0
    assert np.abs(np.diff(psi_cc))[no_switch].max() < 0.05
    assert np.all(np.abs(psi_cc - psi_f) <= math.pi)
    # heading turned the short way at every corner: about +2 pi per lap (NED: north -> east is +)
    assert psi_d[-1] - psi_d[0] == pytest.approx(2 * math.pi * laps, abs=math.pi / 2)


# ------------------------------------------------------------------------------------------
# Purity and reproducibility
# ------------------------------------------------------------------------------------------
def run_mission(p):
    s = initial_guidance_state(p, 0.1, 0.5, 0.0, 0.0, 0.0)
    x = y = 0.0
    states, outs = [], []
    for _ in range(300):
        s, out = guidance_step(s, x, y, H, p)
        x += H * out.u_d * math.cos(out.psi_d)
        y += H * out.u_d * math.sin(out.psi_d)
        states.append(s)
        outs.append(np.array(out, dtype=float))
    return np.array(states), np.array(outs)


def test_identical_inputs_give_bit_identical_outputs():
    p = params(waypoints=((0.0, 0.0), (100.0, 30.0), (-50.0, 120.0)), rho0=8.0)
    s1, o1 = run_mission(p)
    discrete_matrices.cache_clear()
    propagation_rows.cache_clear()
    s2, o2 = run_mission(params(waypoints=[[0, 0], [100, 30], [-50, 120]], rho0=8.0))
    assert np.array_equal(s1, s2) and np.array_equal(o1, o2)


def test_step_does_not_mutate_its_state():
    p = params()
    s = filter_state(0.9, 0.3, -0.2, 0.1, 0.7, -0.4, 0.05)
    before = s.copy()
    new, _ = guidance_step(s, 1.0, 2.0, H, p)
    assert np.array_equal(s, before) and new is not s


@pytest.mark.parametrize("h", [0.0, -0.5, float("nan"), float("inf")])
def test_bad_step_size_rejected(h):
    p = params()
    with pytest.raises(ParameterError, match="h"):
        guidance_step(initial_guidance_state(p, 0, 0, 0, 0, 0), 0.0, 0.0, h, p)


def test_non_finite_measurement_rejected():
    p = params()
    with pytest.raises(ParameterError, match="x_m"):
        guidance_step(initial_guidance_state(p, 0, 0, 0, 0, 0), float("nan"), 0.0, H, p)
