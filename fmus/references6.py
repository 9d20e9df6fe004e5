"""Reference results of the five 6-DOF FMUs in FMI cross-check form, computed from the pure ``models/``
functions: the 6-DOF registry (:data:`REGISTRY6`: sets, inputs, emulators) of the one driver of
:mod:`.references` (its file layout, table format, emulation of fmpy's ``simulate_fmu``, writing and
``--check`` within the tolerance) for ``plant6``, ``sensors6``, ``observer6``, ``guidance6`` and
``controller6``.

Files per folder (``<Model>`` = AuvPlant6, ...): ``<Model>_in.csv``, ``<Model>_ref.csv``,
``<Model>_<variant>_ref.csv``, ``<Model>_ref.opt``. Command line::

    python -m auvcosim.fmus.references6            # write the 6-DOF reference files
    python -m auvcosim.fmus.references6 --check    # list stale files, exit status 1 if any
"""
from __future__ import annotations

import functools
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from auvcosim.models import control6 as c6
from auvcosim.models import controllers as ctl
from auvcosim.models import guidance6 as g6
from auvcosim.models import observers as ob
from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6
from auvcosim.models.integration import METHOD_CODES, IntegratorConfig, integrate_step
from auvcosim.models.npsauv6 import NPSAUV_6DOF, SIXDOF_PARAMETER_SETS, Plant6, plant6_functions, sixdof_parameter_set
from auvcosim.models.regressor6 import RegressorStructure
from auvcosim.models.sixdof import sixdof_nu_dot, sixdof_rhs

from .blocks import sensing
from .interface import Causality
from .references import (ReferenceExperiment, ReferenceSet, Registry, Table, check_registry, load_interface,
                         piecewise_constant, registry_files, sampled_block, registry_inputs, registry_outputs, run_command,
                         waypoint_track, write_registry)

FMU6_FOLDERS = ("plant6", "sensors6", "observer6", "guidance6", "controller6")
MODEL_IDENTIFIERS6 = {"plant6": "AuvPlant6", "sensors6": "AuvSensors6", "observer6": "AuvObserver6",
                      "guidance6": "AuvGuidance6", "controller6": "AuvController6"}
EXPERIMENTS6 = {f: ReferenceExperiment(0.0, 60.0) for f in FMU6_FOLDERS}
# The FMUs' Integer selectors are decoded through the models' code tables, as the slaves do.
_METHODS = METHOD_CODES
_LAWS = ctl.LAW_CODES
_MODIFICATIONS = ctl.MODIFICATION_CODES
_DOF = c6.DOF_NAMES
#: The desired values' FMU variables (guidance6 outputs, controller6 inputs), DESIRED6_NAMES order.
_DESIRED = c6.DESIRED6_VARIABLES


@dataclass(frozen=True)
class ReferenceSet6(ReferenceSet):
    """One reference result of a 6-DOF FMU: :class:`.references.ReferenceSet` with the 6-DOF FMUs'
    model identifiers and experiments."""

    @property
    def model(self) -> str:
        return MODEL_IDENTIFIERS6[self.folder]

    @property
    def experiment(self) -> ReferenceExperiment:
        return EXPERIMENTS6[self.folder]


REFERENCE_SETS6 = (
    ReferenceSet6("plant6"),
    ReferenceSet6("plant6", "healey_lienard", (("plant", 1), ("u0", 1.0), ("z0", 5.0)),
                  "the full Healey & Lienard equations, from 1 m/s at 5 m depth"),
    ReferenceSet6("sensors6"),
    ReferenceSet6("sensors6", "no_added_noise", (("enable_added", False), ("bound_x", 1.0), ("seed", 3)),
                  "no noise on z, phi, theta, w, p, q; +-1 m on x; seed 3"),
    ReferenceSet6("observer6"),
    ReferenceSet6("observer6", "kalman", (("method", 1),), "Kalman-filter observer (12)-(17)"),
    ReferenceSet6("guidance6"),
    ReferenceSet6("guidance6", "level", (("theta_max", 0.0), ("rho0", 5.0)), "no pitch reference, rho0 5 m"),
    ReferenceSet6("controller6"),
    ReferenceSet6("controller6", "dcal", (("law", 1),), "DCAL (32)-(35)"),
    ReferenceSet6("controller6", "pd", (("law", 2),), "PD baseline tau = g(eta) - T^T K_D s"),
)


# -- inputs ---------------------------------------------------------------------------------------------

_TAU6_STEPS = {
    "tau_X": ((2.0, 400.0), (40.0, 100.0)),
    "tau_Y": ((10.0, 200.0), (30.0, 0.0)),
    "tau_Z": ((5.0, 300.0), (25.0, -200.0)),
    "tau_K": ((8.0, 100.0), (12.0, 0.0)),
    "tau_M": ((15.0, -500.0), (35.0, 300.0)),
    "tau_N": ((5.0, 300.0), (15.0, 0.0), (20.0, -300.0), (30.0, 0.0), (45.0, 150.0)),
}


def _smooth_tau6(t: float) -> np.ndarray:
    return np.array([300.0 + 150.0 * math.sin(0.1 * t), 150.0 * math.sin(0.07 * t), 400.0 * math.sin(0.05 * t),
                     80.0 * math.sin(0.2 * t), 600.0 * math.sin(0.06 * t), 200.0 * math.sin(0.05 * t)])


def smooth_truth6(times: np.ndarray) -> np.ndarray:
    """Truth [eta, nu, nu'] (:data:`.sensors6.TRUTH6_NAMES`) at ``times``: the 6-DOF NPS AUV II from 1 m/s at
    5 m depth under :func:`_smooth_tau6`, RK4 with 0.01 s steps and the force varying inside the steps.
    (Computed once per grid: three FMUs' inputs are made from it.)"""
    return _smooth_truth6(tuple(float(t) for t in times)).copy()


@functools.lru_cache(maxsize=4)
def _smooth_truth6(times: tuple) -> np.ndarray:
    p = NPSAUV_6DOF
    cfg = IntegratorConfig(max_step=0.01)

    def rhs(t, x, _u, par):
        return sixdof_rhs(t, x, _smooth_tau6(t), par)

    x = np.zeros(12)
    x[2], x[6] = 5.0, 1.0
    rows = []
    for k, t in enumerate(times):
        rows.append(np.concatenate((x, sixdof_nu_dot(x[:6], x[6:], _smooth_tau6(t), p))))
        if k + 1 < len(times):
            x = integrate_step(rhs, t, x, times[k + 1] - t, None, p, cfg)
    return np.array(rows)


_OBS_NOISE = s6.Sensor6Config(planar=sn.SensorConfig.observer_study(seed=1), bound_z=1.0, bound_phi=0.0,
                              bound_theta=0.0, bound_w=0.0, bound_p=0.0, bound_q=0.0)
_OBS_INPUTS = ("x_m", "y_m", "z_m", "phi_m", "theta_m", "psi_m", "p_m", "q_m", "r_m", "ax_m", "ay_m", "az_m")


def _measured(times):
    truth = smooth_truth6(times)
    st = s6.sensor6_initial_state(_OBS_NOISE)
    out = []
    for k, t in enumerate(times):
        st, m = s6.sensor6_step(st, truth[k], t, _OBS_NOISE)
        out.append(dict(zip(s6.MEASUREMENT6_NAMES, m)))
    return truth, out


def _guidance_defaults():
    p = {v.name: v.start for v in load_interface("guidance6") if v.causality == Causality.parameter}
    n = p["n_waypoints"]
    return tuple((p[f"wp_x[{i}]"], p[f"wp_y[{i}]"], p[f"wp_z[{i}]"]) for i in range(1, n + 1))


def _track(times):
    return waypoint_track(times, [w[:2] for w in _guidance_defaults()], speed=5.0)


def _inputs(folder: str, times) -> dict:
    if folder == "plant6":
        return {n: np.array([piecewise_constant(t, lv) for t in times]) for n, lv in _TAU6_STEPS.items()}
    if folder == "sensors6":
        truth = smooth_truth6(times)
        return {n: truth[:, i] for i, n in enumerate(s6.TRUTH6_NAMES)}
    if folder == "observer6":
        _, meas = _measured(times)
        return {n: np.array([m[n] for m in meas]) for n in _OBS_INPUTS}
    if folder == "guidance6":
        xy = _track(times)
        return {"x_m": xy[:, 0], "y_m": xy[:, 1]}
    if folder == "controller6":
        p = {v.name: v.start for v in load_interface("guidance6") if v.causality == Causality.parameter}
        des = _guidance(p, times, [{"x_m": x, "y_m": y} for x, y in _track(times)])
        truth = smooth_truth6(times)
        cols = {}
        for name in _DESIRED:
            cols[name] = np.array([r[name] for r in des])
        for i, n in enumerate(("x_m", "y_m", "z_m", "phi_m", "theta_m", "psi_m", "u_m", "v_m", "w_m", "p_m", "q_m",
                               "r_m")):
            cols[n] = truth[:, i]
        return cols
    raise KeyError(folder)


# -- the emulated FMUs (the same models calls, with the same arguments, as the slaves) -------------------

def _plant(p, times, rows):
    rhs, nud, par = plant6_functions(tuple(Plant6)[p["plant"]], SIXDOF_PARAMETER_SETS[p["parameter_set"]])
    cfg = IntegratorConfig(method=_METHODS[p["integration_method"]], max_step=p["max_step"], rtol=p["rtol"],
                           atol=p["atol"])
    names = s6.TRUTH6_NAMES
    x = np.array([p[f"{n}0"] for n in names[:12]])
    acc = nud(x[:6], x[6:], np.zeros(6), par)
    result = [dict(zip(names, [*x, *acc]))]
    for k in range(len(times) - 1):
        tau = np.array([rows[k][f"tau_{n}"] for n in "XYZKMN"])
        x = integrate_step(rhs, times[k], x, times[k + 1] - times[k], tau, par, cfg)
        acc = nud(x[:6], x[6:], tau, par)
        result.append(dict(zip(names, [*x, *acc])))
    return result


def _sensors(p, times, rows):
    return sampled_block(sensing.sensor6_config(p.__getitem__), times, rows, s6.sensor6_initial_state,
                         s6.sensor6_step, s6.TRUTH6_NAMES, s6.MEASUREMENT6_NAMES)


def _observer(p, times, rows):
    gains = ob.ObserverGains(K10=tuple(p[f"K10[{i}]"] for i in (1, 2, 3)), K20=tuple(p[f"K20[{i}]"] for i in (1, 2, 3)),
                             T=p["T"], K00=tuple(p[f"K00[{i}]"] for i in (1, 2, 3)))
    kal = ob.KalmanConfig(Q=tuple(p[f"Q[{i}]"] for i in range(1, 7)), R=tuple(p[f"R[{i}]"] for i in (1, 2, 3)),
                          P0=tuple(p[f"P0[{i}]"] for i in range(1, 7)))
    v0, x0 = (p["u_hat0"], p["v_hat0"], p["w_hat0"]), (p["x_hat0"], p["y_hat0"], p["z_hat0"])
    method = p["method"]
    st = (ob.kalman_initial_state(v0, x0, kal) if method == 1 else
          ob.acc_observer_initial_state(v0, x0) if method == 2 else ob.observer_initial_state(v0, x0))
    held = [rows[0][n] for n in _OBS_INPUTS]

    def out(s):
        return dict(zip(ob.OBSERVER_STATE_NAMES, s[:6]))

    result = [out(st)]
    for k in range(len(times) - 1):
        h = times[k + 1] - times[k]
        x, y, z, phi, theta, psi, pp, q, r, ax, ay, az = (float(v) for v in held)
        att, omega, pos = (phi, theta, psi), (pp, q, r), (x, y, z)
        if method == 2:
            st = ob.acc_observer_step(st, pos, att, omega, h, gains)
        else:
            a_c = ob.acceleration_correction(att, omega, (0.0, 0.0, 0.0), (p["r_a_x"], p["r_a_y"], p["r_a_z"]), p["g"])
            args = (st, pos, att, omega, (ax, ay, az), a_c, h)
            st = ob.kalman_step(*args, kal) if method == 1 else ob.observer_step(*args, gains)
        held = [rows[k][n] for n in _OBS_INPUTS]
        result.append(out(st))
    return result


def _guidance(p, times, rows):
    n = p["n_waypoints"]
    wps = tuple((float(p[f"wp_x[{i}]"]), float(p[f"wp_y[{i}]"]), float(p[f"wp_z[{i}]"])) for i in range(1, n + 1))
    gp = g6.Guidance6Parameters(waypoints=wps, u_c=p["u_c"], v_c=p["v_c"], rho0=p["rho0"], theta_max=p["theta_max"],
                                zeta=p["zeta"], w_n=p["w_n"], T=p["T"], T_f=p["T_f"])

    def out(hout, des):
        d = {name: float(des[j]) for j, name in enumerate(_DESIRED)}
        d.update(wp_index=int(hout.wp_index), finished=bool(hout.finished), psi_c=float(hout.psi_c))
        return d

    z = g6.initial_guidance6_state(gp, p["psi0"], p["u0"], p["v0"], rows[0]["x_m"], rows[0]["y_m"], p["z0"], p["theta0"])
    z, hout, des = g6.guidance6_sample(z, rows[0]["x_m"], rows[0]["y_m"], gp)
    result = [out(hout, des)]
    for k in range(len(times) - 1):
        z = g6.guidance6_propagate(z, times[k + 1] - times[k], gp)
        z, hout, des = g6.guidance6_sample(z, rows[k]["x_m"], rows[k]["y_m"], gp)
        result.append(out(hout, des))
    return result


_CTRL_INPUTS = (_DESIRED + ("x_m", "y_m", "z_m", "phi_m", "theta_m", "psi_m", "u_m", "v_m", "w_m", "p_m", "q_m", "r_m"))


def _controller(p, times, rows):
    par = sixdof_parameter_set(SIXDOF_PARAMETER_SETS[p["parameter_set"]])
    S = RegressorStructure.of(par)
    n = S.size
    mod = _MODIFICATIONS[p["modification"]]
    kw = {} if p["dcal_paper_gains"] else dict(K_p=tuple(p[f"K_p[{i}]"] for i in range(1, 7)),
                                                K_d=tuple(p[f"K_d[{i}]"] for i in range(1, 7)))
    theta0 = np.array([p[f"theta0[{i}]"] for i in range(1, n + 1)], dtype=float)
    tbar = None
    if mod is not ctl.Modification.NONE:
        tbar = tuple(theta0) if p["theta_bar_is_theta0"] else tuple(p[f"theta_bar[{i}]"] for i in range(1, n + 1))
    cfg = c6.Controller6Config(law=_LAWS[p["law"]], adaptive=bool(p["adaptive"]),
                               position=tuple(bool(p[f"position_{d}"]) for d in _DOF),
                               Lambda=tuple(p[f"Lambda[{i}]"] for i in range(1, 7)),
                               K_D=tuple(p[f"K_D[{i}]"] for i in range(1, 7)),
                               K_f=tuple(p[f"K_f[{i}]"] for i in range(1, 7)),
                               Gamma=np.array([p[f"Gamma[{i}]"] for i in range(1, n + 1)]), modification=mod,
                               mod_gain=p["mod_gain"], theta_bar=tbar, **kw)

    def call(theta, held, h):
        return c6.controller6_step(theta, held[:18], held[18:24], held[24:30], h, cfg, par, S)

    def out(theta, tau, s):
        d = {f"tau_{c}": float(v) for c, v in zip("XYZKMN", tau)}
        d["n_theta"] = n
        th = np.zeros(31)
        th[:n] = theta
        d.update({f"theta_hat[{i + 1}]": float(v) for i, v in enumerate(th)})
        d.update({f"s[{i + 1}]": float(v) for i, v in enumerate(s)})
        return d

    held = np.array([rows[0][c] for c in _CTRL_INPUTS])
    theta = theta0
    _, tau, s = call(theta, held, 0.5)
    result = [out(theta, tau, s)]
    for k in range(len(times) - 1):
        h = times[k + 1] - times[k]
        theta, _, _ = call(theta, held, h)
        held = np.array([rows[k][c] for c in _CTRL_INPUTS])
        _, tau, s = call(theta, held, h)
        result.append(out(theta, tau, s))
    return result


_EMULATORS = {"plant6": _plant, "sensors6": _sensors, "observer6": _observer, "guidance6": _guidance,
              "controller6": _controller}


REGISTRY6 = Registry("auvcosim.fmus.references6", REFERENCE_SETS6,
                     {f: functools.partial(_inputs, f) for f in FMU6_FOLDERS}, _EMULATORS)


def reference_inputs6(folder: str) -> Table:
    """The ``_in.csv`` table of a 6-DOF FMU (:func:`.references.registry_inputs`)."""
    return registry_inputs(REGISTRY6, folder)


def reference_outputs6(ref: ReferenceSet6, inputs: Table | None = None) -> Table:
    """The ``_ref.csv`` table of a 6-DOF reference set (:func:`.references.registry_outputs`)."""
    return registry_outputs(REGISTRY6, ref, inputs)


def expected_files(root: Path | None = None) -> dict:
    return registry_files(REGISTRY6, root)


def write_references6(root: Path | None = None) -> list:
    return write_registry(REGISTRY6, root)


def check_references6(root: Path | None = None) -> list:
    """Problems (missing or stale 6-DOF reference files) by the rule of :func:`.references.compare_file`."""
    return check_registry(REGISTRY6, root)


def main(argv: Sequence[str] | None = None) -> int:
    return run_command(REGISTRY6, argv, __doc__.split("\n")[0])


if __name__ == "__main__":
    sys.exit(main())
