"""The controller FMU's own behaviour through FMI (fmus/controller, models/controllers.py).

* what it computes: for every law code (``law`` = k selects ``LAW_CODES[k]``), every robust modification
  (``MODIFICATION_CODES``), fixed or adaptive estimate and DCAL's own gains, tau, s and theta_hat at each
  communication point are ``controller_step`` of the model, bit for bit, with theta^ advanced by the
  step size of each doStep on a grid of unequal steps;
* timing: tau has direct feedthrough from the inputs sampled at its own communication point, the
  estimate it uses does not; the measured heading may be wrapped while psi_d is not;
* its FMU state: theta^ and the held inputs travel with it.

Checks common to all FMUs are in test_all_fmus.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from auvcosim.fmus import references as refs
from auvcosim.models import controllers as ctl
from auvcosim.models.kinematics import wrap_angle
from auvcosim.models.params import PAPER
from fmu_helpers import assert_bits_equal, check_state_restore, inputs, set_id, sets_of

INPUTS = ctl.DESIRED_NAMES + ("psi_m", "u_m", "v_m", "r_m")
OUTPUTS = ("tau_X", "tau_Y", "tau_N", *(f"theta_hat[{i}]" for i in range(1, 9)), "s[1]", "s[2]", "s[3]")
STEPS = [0.5, 0.25, 0.3, 1.0, 0.1, 0.5, 0.75] * 6


def vec(name: str, values) -> dict:
    return {f"{name}[{i}]": float(v) for i, v in enumerate(values, 1)}


THETA0 = vec("theta0", 0.8 * np.asarray(PAPER.theta))          # a wrong initial estimate: adaptation acts
CASES = {
    **{f"law_{ctl.LAW_CODES[k].value}": {"law": k} for k in range(len(ctl.LAW_CODES))},
    **{f"modification_{ctl.MODIFICATION_CODES[k].value}": {"modification": k, "mod_gain": 0.05}
       for k in range(1, len(ctl.MODIFICATION_CODES))},
    "modification_towards_theta_bar": {"modification": 1, "mod_gain": 0.05, "theta_bar_is_theta0": False,
                                       **vec("theta_bar", 1.1 * np.asarray(PAPER.theta))},
    "fixed_theta": {"adaptive": False},
    "dcal_own_gains": {"law": 1, "dcal_paper_gains": False, **vec("K_p", (300.0, 400.0, 600.0)),
                       **vec("K_d", (4000.0, 4500.0, 5500.0)), **vec("K_f", (0.0, 0.0, 20.0))},
    "other_gains": {**vec("Lambda", (0.1, 0.1, 0.2)), **vec("K_D", (4000.0, 6000.0, 7000.0)),
                    **vec("Gamma", (50.0, 80.0, 100.0, 120.0, 150.0, 90.0, 70.0, 60.0))},
}


def config(p: dict) -> ctl.ControllerConfig:
    """The models' configuration for FMU parameters ``p`` (the FMU's defaults for the others)."""
    p = {**refs.parameter_defaults("controller"), **p}

    def diag(name, n=3):
        return tuple(p[f"{name}[{i}]"] for i in range(1, n + 1))

    mod = ctl.MODIFICATION_CODES[p["modification"]]
    tbar = None if mod is ctl.Modification.NONE else diag("theta0" if p["theta_bar_is_theta0"] else "theta_bar", 8)
    gains = {} if p["dcal_paper_gains"] else {"K_p": diag("K_p"), "K_d": diag("K_d")}
    return ctl.ControllerConfig(law=ctl.LAW_CODES[p["law"]], adaptive=p["adaptive"], Lambda=diag("Lambda"),
                                K_D=diag("K_D"), K_f=diag("K_f"), Gamma=diag("Gamma", 8), modification=mod,
                                mod_gain=p["mod_gain"], theta_bar=tbar, **gains)


def input_rows(n: int, seed: int = 2) -> np.ndarray:
    """Desired states with an unwrapped psi_d growing past pi; measurements near them, psi_m wrapped."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 40.0, n)
    psi_d = 2.5 + 0.05 * t
    des = np.column_stack([psi_d, np.full(n, 0.05), 0.002 * np.sin(t), 1.0 + 0.2 * np.sin(0.1 * t),
                           0.02 * np.cos(0.1 * t), 0.05 * np.sin(0.2 * t), 0.01 * np.cos(0.2 * t)])
    meas = np.column_stack([[wrap_angle(a) for a in psi_d + 0.05 * rng.normal(size=n)],
                            des[:, 3] + 0.1 * rng.normal(size=n), des[:, 5] + 0.05 * rng.normal(size=n),
                            0.05 + 0.01 * rng.normal(size=n)])
    return np.column_stack([des, meas])


def fmu_run(fmu_dirs, fmi_instance, params, rows, steps, name="inst") -> np.ndarray:
    """OUTPUTS after initialisation with rows[0] and after each doStep of size steps[k], row k + 1 set
    before it."""
    inst = fmi_instance(fmu_dirs["controller"], name, **params, **dict(zip(INPUTS, rows[0])))
    out = [inst.get(*OUTPUTS)]
    for k, h in enumerate(steps):
        inst.set(**dict(zip(INPUTS, rows[k + 1])))
        inst.step(h)
        out.append(inst.get(*OUTPUTS))
    assert inst.errors() == []
    return np.array(out, dtype=float)


def model_run(params, rows, steps) -> np.ndarray:
    """The same from controller_step: tau_k with theta^_k and the inputs of t_k; theta^ advanced over each
    step with the inputs of its start."""
    cfg = config(params)
    p = {**refs.parameter_defaults("controller"), **params}
    theta = ctl.initial_state(tuple(p[f"theta0[{i}]"] for i in range(1, 9)))
    out = []
    for k in range(len(rows)):
        if k:
            theta, _, _ = ctl.controller_step(theta, rows[k - 1][:7], rows[k - 1][7:], steps[k - 1], cfg)
        _, tau, s = ctl.controller_step(theta, rows[k][:7], rows[k][7:], 0.5, cfg)
        out.append([*tau, *theta, *s])
    return np.array(out)


# -- what it computes, and when ---------------------------------------------------------------------------

@pytest.mark.parametrize("case", CASES)
def test_tau_and_estimate_are_the_models_controller_step(fmu_dirs, fmi_instance, case):
    params = {**THETA0, **CASES[case]}
    rows = input_rows(len(STEPS) + 1)
    got = fmu_run(fmu_dirs, fmi_instance, params, rows, STEPS)
    assert_bits_equal(got, model_run(params, rows, STEPS), case)
    theta = got[:, 3:11]
    adaptive_law = ctl.LAW_CODES[params.get("law", 0)] in (ctl.ControlLaw.ASB, ctl.ControlLaw.DCAL)
    if adaptive_law and params.get("adaptive", True):
        assert np.all(np.any(np.diff(theta, axis=0) != 0.0, axis=1))    # the estimate moves at every step
    if not params.get("adaptive", True):
        assert np.all(theta == theta[0])


def test_the_law_and_modification_codes_matter(fmu_dirs, fmi_instance):
    """Each law code gives its own tau; each modification code (with ASB) its own estimate."""
    rows = input_rows(len(STEPS) + 1)

    def run(params, name):
        return fmu_run(fmu_dirs, fmi_instance, {**THETA0, **params}, rows, STEPS, name)

    taus = {run({"law": k}, f"law{k}")[1:, :3].tobytes() for k in range(len(ctl.LAW_CODES))}
    assert len(taus) == len(ctl.LAW_CODES)
    estimates = {run({"modification": k, "mod_gain": 0.05}, f"mod{k}")[2:, 3:11].tobytes()
                 for k in range(len(ctl.MODIFICATION_CODES))}
    assert len(estimates) == len(ctl.MODIFICATION_CODES)


def test_tau_feeds_through_and_the_estimate_does_not(fmu_dirs, fmi_instance):
    """Inputs set before a doStep are sampled at its end: they change that point's tau and s, not the
    theta^ used there (advanced with the inputs of the step's start)."""
    rows = input_rows(3)
    a = fmu_run(fmu_dirs, fmi_instance, THETA0, rows, [0.5, 0.5], "a")
    moved = rows.copy()
    moved[1, INPUTS.index("u_m")] += 0.3
    moved[1, INPUTS.index("psi_m")] = wrap_angle(moved[1, INPUTS.index("psi_m")] + 0.2)
    b = fmu_run(fmu_dirs, fmi_instance, THETA0, moved, [0.5, 0.5], "b")
    assert_bits_equal(b[:1], a[:1], "t_0")
    assert_bits_equal(b[1, 3:11], a[1, 3:11], "theta_hat at t_1")
    assert np.all(b[1, :3] != a[1, :3]) and b[1, 11] != a[1, 11] and b[1, 13] != a[1, 13]
    assert np.any(b[2, 3:11] != a[2, 3:11])      # the next estimate does see them


def test_the_reference_inputs_wrap_the_measured_heading_and_not_psi_d():
    c = inputs("controller")
    assert np.max(c.column("psi_d")) > math.pi and np.max(np.abs(c.column("psi_m"))) <= math.pi


# -- FMU state ---------------------------------------------------------------------------------------------

@pytest.mark.parametrize("ref", sets_of("controller"), ids=set_id)
def test_fmu_state_restore_continues_bit_identically(fmu_dirs, fmi_instance, ref):
    check_state_restore(fmu_dirs, fmi_instance, ref)
