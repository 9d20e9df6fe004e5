"""3-D guidance (models/guidance6.py), the 6-DOF sensors (models/sensors6.py) and the 3-D observer with them."""
import math

import numpy as np
import pytest

from auvcosim.models import guidance as gd
from auvcosim.models import guidance6 as g6
from auvcosim.models import observers as ob
from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6
from auvcosim.models.errors import ParameterError
from auvcosim.models.integration import rk4_step
from auvcosim.models.npsauv6 import NPSAUV_6DOF
from auvcosim.models.sixdof import sixdof_nu_dot, sixdof_rhs

WP3 = ((0, 0, 0), (100, 0, 10), (150, 100, 20), (50, 150, 5), (-50, 50, 15), (0, 0, 0))


def test_horizontal_part_is_the_3dof_guidance_bit_for_bit():
    p6 = g6.Guidance6Parameters(waypoints=WP3, u_c=1.0, v_c=0.1, rho0=10.0)
    p3 = gd.GuidanceParameters(waypoints=[w[:2] for w in WP3], u_c=1.0, v_c=0.1, rho0=10.0)
    s6_, s3 = g6.initial_guidance6_state(p6, 0.3, 0.5, 0.0, 1.0, 2.0), gd.initial_guidance_state(p3, 0.3, 0.5, 0.0, 1.0, 2.0)
    rng = np.random.default_rng(1)
    pos = np.array([1.0, 2.0])
    for _ in range(600):
        pos = pos + rng.normal(size=2) * 2.0
        s6_, hout, des = g6.guidance6_step(s6_, pos[0], pos[1], 0.5, p6)
        s3, out3 = gd.guidance_step(s3, pos[0], pos[1], 0.5, p3)
        assert np.array_equal(s6_[:10], s3) and hout == out3
        assert (des[5], des[11], des[17], des[6], des[7]) == (out3.psi_d, out3.r_d, out3.rdot_d, out3.u_d, out3.v_d)
        assert des[3] == des[9] == des[15] == 0.0                                  # phi_d = 0


def test_depth_and_pitch_references_follow_the_waypoint_depth():
    p = g6.Guidance6Parameters(waypoints=((0, 0, 0), (1000, 0, 10.0)), u_c=1.0, v_c=0.0, rho0=10.0)
    st = g6.initial_guidance6_state(p, 0.0, 1.0, 0.0, 0.0, 0.0)
    zs, ths = [], []
    for k in range(400):
        new, hout, des = g6.guidance6_step(st, k * 0.5, 0.0, 0.5, p)
        zs.append(des[2])
        ths.append(des[4])
        # outputs at t_k: z_d, z_d', z_d'' of the chain (41)/(36) held in the state at t_k
        assert (des[2], des[8]) == (st[11], st[12])
        assert des[14] == pytest.approx(p.w_n ** 2 * (st[10] - st[11]) - 2 * p.w_n * st[12], rel=1e-12, abs=1e-15)
        st = new
    zs, ths = np.array(zs), np.array(ths)
    assert np.all(np.diff(zs) >= -1e-12) and zs[-1] == pytest.approx(10.0, abs=0.05)   # no overshoot (zeta = 1)
    assert ths.min() < -math.radians(1.0) and ths.min() >= -p.theta_max                # nose down while diving
    assert abs(ths[-1]) < math.radians(0.3)                                             # level again at depth
    level = g6.Guidance6Parameters(waypoints=((0, 0, 0), (1000, 0, 10.0)), u_c=1.0, v_c=0.0, rho0=10.0, theta_max=0.0)
    st = g6.initial_guidance6_state(level, 0.0, 1.0, 0.0, 0.0, 0.0)
    for k in range(100):
        st, _, des = g6.guidance6_step(st, k * 0.5, 0.0, 0.5, level)
        assert des[4] == 0.0


def test_los_angle_never_jumps_by_two_pi_in_3d():
    p = g6.Guidance6Parameters(waypoints=((0, 0, 0), (-1000, 0, 5)), u_c=1.0, v_c=0.0, rho0=5.0)
    st = g6.initial_guidance6_state(p, math.pi - 0.01, 1.0, 0.0, 0.0, 0.0)
    prev, raw = None, []
    for k in range(400):
        x = -0.5 * k
        st, hout, des = g6.guidance6_step(st, x, 0.5 if k % 2 else -0.5, 0.5, p)   # LOS angle near +-pi
        if prev is not None:
            assert abs(hout.psi_c_cont - prev) < 0.5
        prev = hout.psi_c_cont
        raw.append(hout.psi_c)
    assert max(raw) > 3.0 and min(raw) < -3.0                                     # atan2 did flip sign


def test_guidance6_bad_waypoints_are_a_clear_error():
    with pytest.raises(ParameterError, match="waypoints has shape"):
        g6.Guidance6Parameters(waypoints=((0, 0, 0, 1), (1, 1, 1, 1)), u_c=1.0, v_c=0.0, rho0=1.0)
    with pytest.raises(ParameterError, match="theta_max"):
        g6.Guidance6Parameters(waypoints=((0, 0), (1, 1)), u_c=1.0, v_c=0.0, rho0=1.0, theta_max=2.0)


def test_planar_channels_draw_exactly_the_3dof_noise_whatever_the_added_channels():
    cfg3 = sn.SensorConfig(bound_x=1.0, bound_y=1.0, bound_ax=0.01, seed=42)
    rng = np.random.default_rng(2)
    st3 = sn.sensor_initial_state(cfg3)
    configs = [s6.Sensor6Config(planar=cfg3), s6.Sensor6Config(planar=cfg3, enable_added=False),
               s6.Sensor6Config(planar=cfg3, bound_z=5.0, bound_q=0.0)]
    states = [s6.sensor6_initial_state(c) for c in configs]
    t = 0.0
    for k in range(300):
        t += (0.5, 0.25, 1.0)[k % 3]                                             # also skipped instants
        x = np.concatenate(([*rng.normal(size=2) * 10, 0.0, 0.0, 0.0, rng.normal()], [*rng.normal(size=2), 0, 0, 0,
                                                                                  rng.normal() * 0.1]))
        acc = rng.normal(size=6) * [0.1, 0.1, 0, 0, 0, 0.01]
        acc[2:5] = 0.0
        st3, m3 = sn.sensor_step(st3, sn.truth_vector(x[[0, 1, 5, 6, 7, 11]], acc[[0, 1, 5]]), t, cfg3)
        for i, c in enumerate(configs):
            states[i], m6 = s6.sensor6_step(states[i], s6.truth6_vector(x, acc), t, c)
            np.testing.assert_allclose(m6[:9], m3, rtol=0, atol=1e-15)
            if i == 1:
                assert np.all(m6[9:] == 0.0)
            else:
                assert np.all(np.abs(m6[9:]) <= c.added_gain)


def test_sensor6_state_restores_bit_for_bit_and_noise_is_bounded():
    cfg = s6.Sensor6Config(planar=sn.PAPER_NOISE.with_values(seed=7))
    st = s6.sensor6_initial_state(cfg)
    truth = np.zeros(18)
    for k in range(20):
        st, _ = s6.sensor6_step(st, truth, 0.5 * k, cfg)
    saved = st.copy()
    a = [s6.sensor6_step(st, truth, 0.5 * (20 + k), cfg)[1] for k in range(1)]
    ms = []
    for k in range(50):
        st, m = s6.sensor6_step(st, truth, 0.5 * (20 + k), cfg)
        ms.append(m)
    st2 = saved.copy()
    for k in range(50):
        st2, m = s6.sensor6_step(st2, truth, 0.5 * (20 + k), cfg)
        assert np.array_equal(m, ms[k])
    assert np.array_equal(a[0], ms[0])
    ms = np.array(ms)
    bounds = np.concatenate((cfg.planar.noise_gain, cfg.added_gain))
    bounds[6:8] = 0.0
    assert np.all(np.abs(ms[:, :9][:, [0, 1, 2, 3, 4, 5]]) <= bounds[:6])
    assert np.all(np.abs(ms[:, 9:]) <= cfg.added_gain) and np.abs(ms[:, 9:]).max() > 0.5 * cfg.added_gain.min()
    np.testing.assert_allclose(ms[:, 8], -9.81, atol=1e-12)                       # a_z = -g level


def test_accelerometer_with_lever_arm_and_gravity_in_6dof():
    r_a = (0.5, -0.2, 0.1)
    cfg = s6.Sensor6Config(planar=sn.NO_NOISE.with_values(r_a=r_a))
    rng = np.random.default_rng(3)
    for _ in range(20):
        x = np.concatenate((rng.normal(size=3), rng.uniform(-0.5, 0.5, 3), rng.normal(size=6) * 0.3))
        nd = rng.normal(size=6) * 0.1
        m = s6.true_output6(s6.truth6_vector(x, nd), cfg)
        w, v = x[9:12], x[6:9]
        expect = nd[:3] + np.cross(w, v) + np.cross(nd[3:], r_a) + np.cross(w, np.cross(w, r_a)) + \
            sn.gravity_g1(x[3:6], 9.81)
        np.testing.assert_allclose(m[6:9], expect, rtol=1e-12, atol=1e-12)


def test_observer_in_3d_estimates_the_velocity_of_a_diving_turning_vehicle():
    """(10)-(11) with x in R^3, q = [phi, theta, psi] and omega measured, a from the 6-DOF accelerometer:
    started with a 0.5 m/s error, the estimate converges to the true body velocity while the vehicle
    dives, rolls and turns (noise-free sensors, K10 = 0.1, K20 = 1)."""
    p = NPSAUV_6DOF
    gains = ob.ObserverGains(K10=0.1, K20=1.0)
    cfg = s6.Sensor6Config(planar=sn.NO_NOISE)
    x = np.array([0, 0, 5.0, 0.05, -0.1, 0.2, 1.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    tau = np.array([60.0, 200.0, 300.0, 50.0, -400.0, 300.0])
    st = s6.sensor6_initial_state(cfg)
    obs = ob.observer_initial_state(x[6:9] + 0.5, x[:3])
    acc = sixdof_nu_dot(x[:6], x[6:], tau, p)
    errs = []
    for k in range(240):
        st, m = s6.sensor6_step(st, s6.truth6_vector(x, acc), 0.5 * k, cfg)
        errs.append(np.linalg.norm(obs[:3] - x[6:9]))
        q, omega = (m[10], m[11], m[2]), (m[13], m[14], m[5])
        a_c = ob.acceleration_correction(q, omega, (0, 0, 0), (0, 0, 0), 9.81)
        obs = ob.observer_step(obs, (m[0], m[1], m[9]), q, omega, m[6:9], a_c, 0.5, gains)
        for j in range(10):
            x = rk4_step(sixdof_rhs, 0.5 * k + 0.05 * j, x, 0.05, tau, p, 1)
        acc = sixdof_nu_dot(x[:6], x[6:], tau, p)
    assert abs(x[3]) > 0.01 and abs(x[11]) > 0.01                               # it really rolls and turns
    assert errs[0] > 0.8 and max(errs[-40:]) < 0.02


def test_observer_3d_forcing_in_closed_form_equals_the_exponential():
    """The 3-D path's forcing term Psi(omega_e) (Rodrigues + per-axis closed form) against the 9x9
    matrix exponential, for isotropic, diagonal and the paper's gains and rates from 1e-6 to 1 rad/s."""
    rng = np.random.default_rng(11)
    for g in (ob.PAPER_GAINS, ob.ObserverGains(K10=0.1, K20=1.0), ob.ObserverGains(K10=(0.1, 0.01, 0.2), K20=(1, 0.5, 2))):
        for _ in range(30):
            w = rng.normal(size=3) * 10.0 ** rng.uniform(-6, 0)
            for h in (0.1, 0.5):
                a, b = ob._forcing_closed(g, h, w), ob._forcing(g, h, w)
                np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-14 * np.abs(b).max())
    assert ob._forcing_closed(ob.ObserverGains(K10=[[0.1, 0.01, 0], [0.01, 0.1, 0], [0, 0, 0.1]]), 0.5,
                              np.array([0.0, 0.1, 0.2])) is None                    # non-diagonal: exponential
