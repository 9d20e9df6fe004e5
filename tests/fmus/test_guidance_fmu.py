"""The guidance FMU's own behaviour through FMI (fmus/guidance, models/guidance.py).

* what it computes: outputs and state are the models' ``guidance_sample`` / ``guidance_propagate`` (the two
  halves of ``guidance_step``), bit for bit, with the way-points and every filter constant given as
  parameters (only the first ``n_waypoints`` used), on a grid of unequal steps;
* way-point switching (43): a way-point is accepted when the measured position is within ``rho0`` (the
  boundary included), several in one sample when they are that close, ``finished`` once the last one is
  accepted, after which the heading command is held; psi_c is the LOS angle (42) to the active way-point;
* angles: around two laps of a square the LOS angle psi_c (wrapped to [-pi, pi]) jumps by 2 pi, the desired
  heading psi_d never does -- it grows continuously past 3 pi;
* its FMU state: the filter state, the active way-point and the held command travel with it.

Checks common to all FMUs are in test_all_fmus.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from auvcosim.fmus import references as refs
from auvcosim.models import guidance as gd
from auvcosim.models.kinematics import wrap_angle
from fmu_helpers import DEFAULT, assert_bits_equal, check_state_restore, committed, set_id, sets_of

OUTPUTS = ("psi_d", "r_d", "rdot_d", "u_d", "udot_d", "v_d", "vdot_d", "wp_index", "finished", "psi_c")
STATE = tuple(f"z[{i}]" for i in range(1, gd.N_GUIDANCE_STATES + 1))


def waypoint_params(waypoints) -> dict:
    """FMU parameters of a way-point list: n_waypoints and the first wp_x[i], wp_y[i]."""
    p = {"n_waypoints": len(waypoints)}
    for i, (x, y) in enumerate(waypoints, 1):
        p[f"wp_x[{i}]"], p[f"wp_y[{i}]"] = x, y
    return p


def fmu_run(fmu_dirs, fmi_instance, params, positions, steps, name="inst"):
    """(outputs, states) after initialisation at positions[0] and after each doStep of size steps[k] with
    positions[k + 1] set before it (sampled at the end of that step)."""
    inst = fmi_instance(fmu_dirs["guidance"], name, **params, x_m=positions[0][0], y_m=positions[0][1])
    out, states = [inst.get(*OUTPUTS)], [inst.get(*STATE)]
    for k, h in enumerate(steps):
        inst.set(x_m=positions[k + 1][0], y_m=positions[k + 1][1])
        inst.step(h)
        out.append(inst.get(*OUTPUTS))
        states.append(inst.get(*STATE))
    assert inst.errors() == []
    return np.array(out, dtype=float), np.array(states, dtype=float)


# -- what it computes, and when ---------------------------------------------------------------------------

def test_outputs_and_state_are_the_models_on_unequal_steps(fmu_dirs, fmi_instance):
    wps = ((0.0, 0.0), (60.0, 10.0), (80.0, 70.0), (-20.0, 60.0), (-40.0, -30.0))
    params = {**waypoint_params(wps), "u_c": 1.5, "v_c": 0.1, "rho0": 8.0, "zeta": 0.8, "w_n": 0.2, "T": 6.0,
              "T_f": 4.0, "psi0": 0.4, "u0": 0.5, "v0": -0.05}
    steps = [0.5, 0.25, 0.3, 1.0, 0.1, 0.5, 0.75] * 33     # 112 s: the 317 m track at 3 m/s, to its end
    t = np.concatenate(([0.0], np.cumsum(steps)))
    positions = refs.waypoint_track(t, wps, speed=3.0)
    got, states = fmu_run(fmu_dirs, fmi_instance, params, positions, steps)
    p = gd.GuidanceParameters(waypoints=wps, u_c=1.5, v_c=0.1, rho0=8.0, zeta=0.8, w_n=0.2, T=6.0, T_f=4.0)
    z = gd.initial_guidance_state(p, 0.4, 0.5, -0.05, *positions[0])
    z, out = gd.guidance_sample(z, *positions[0], p)
    want, want_z = [out[:10]], [z]
    for k, h in enumerate(steps):
        z, out = gd.guidance_sample(gd.guidance_propagate(z, h, p), *positions[k + 1], p)
        want.append(out[:10])
        want_z.append(z)
    assert_bits_equal(states, want_z, "guidance state")
    assert_bits_equal(got, np.array(want, dtype=float), "guidance outputs")
    assert got[-1, OUTPUTS.index("finished")] == 1.0   # the track was followed to its end


def test_way_points_switch_on_the_circle_of_acceptance(fmu_dirs, fmi_instance):
    """rho0 = 5 m; the table gives the active way-point and `finished` expected at each measured position.
    The sixth default way-point (0, 0) lies beyond n_waypoints = 5 and is never used."""
    wps = ((0.0, 0.0), (50.0, 0.0), (52.0, 1.0), (50.0, 50.0), (0.0, 50.0))
    table = [((0.0, 0.0), 1, False),       # the first way-point is the start: accepted at initialisation
             ((20.0, 0.0), 1, False),
             ((44.9, 0.0), 1, False),      # 5.1 m away
             ((50.0, 0.0), 3, False),      # on way-point 1, and way-point 2 is 2.2 m away: both in one sample
             ((50.0, 40.0), 3, False),
             ((50.0, 45.0), 4, False),     # exactly rho0 away: accepted (the boundary is included)
             ((10.0, 51.0), 4, False),
             ((3.0, 54.0), 5, True),       # 3-4-5: exactly rho0 from the last way-point
             ((100.0, -100.0), 5, True),   # finished stays, the command is held
             ((-30.0, 20.0), 5, True)]
    params = {**waypoint_params(wps), "rho0": 5.0}
    got, _ = fmu_run(fmu_dirs, fmi_instance, params, [pos for pos, _, _ in table], [0.5] * (len(table) - 1))
    k, fin, psi_c = (got[:, OUTPUTS.index(n)] for n in ("wp_index", "finished", "psi_c"))
    assert k.tolist() == [i for _, i, _ in table]
    assert fin.tolist() == [float(f) for _, _, f in table]
    for ((x, y), i, f), angle in zip(table, psi_c):
        if not f:
            assert angle == math.atan2(wps[i][1] - y, wps[i][0] - x)     # (42) to the active way-point
    held = psi_c[fin == 1.0]
    assert np.all(held == held[0])
    assert abs(wrap_angle(held[0] - psi_c[fin == 0.0][-1])) < 1e-12    # the last command before finishing


def test_the_desired_heading_never_jumps_by_two_pi(fmu_dirs, fmi_instance):
    """Two laps of a 100 m square, turning the same way: psi_c crosses +-pi (jumps by more than pi), psi_d
    changes by less than 0.1 rad per 0.5 s step and ends beyond 3 pi (unwrapped)."""
    square = ((0.0, 0.0), (100.0, 0.0), (100.0, 100.0), (0.0, 100.0))
    wps = square * 2 + ((0.0, 0.0),)
    n = 480
    positions = refs.waypoint_track(np.arange(n + 1) * 0.5, wps, speed=4.0)
    got, _ = fmu_run(fmu_dirs, fmi_instance, waypoint_params(wps), positions, [0.5] * n)
    psi_c, psi_d = got[:, OUTPUTS.index("psi_c")], got[:, OUTPUTS.index("psi_d")]
    assert np.all(np.abs(psi_c) <= math.pi)
    assert np.sum(np.abs(np.diff(psi_c)) > math.pi) >= 2
    assert np.max(np.abs(np.diff(psi_d))) < 0.1
    assert psi_d[-1] > 3.0 * math.pi
    assert got[-1, OUTPUTS.index("finished")] == 1.0


def test_the_reference_track_crosses_pi_and_finishes():
    """The committed default reference: psi_c jumps across +-pi, psi_d does not; all six way-points done."""
    g = committed(DEFAULT["guidance"])
    psi_c = g.column("psi_c")
    assert np.any(np.abs(np.diff(psi_c)) > math.pi)          # the LOS angle jumps across +-pi ...
    assert np.max(np.abs(np.diff(g.column("psi_d")))) < 0.1   # ... the desired heading does not
    assert g.column("finished")[-1] == 1 and g.column("wp_index")[-1] == 6


# -- FMU state ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("ref", sets_of("guidance"), ids=set_id)
def test_fmu_state_restore_continues_bit_identically(fmu_dirs, fmi_instance, ref):
    check_state_restore(fmu_dirs, fmi_instance, ref)
