"""The 6-DOF AUV system of five FMUs (plant6, sensors6, observer6, guidance6, controller6), from a
:class:`.closed_loop6.Mission6Config`, for the generic master.

    plant6 --(eta, nu, nu')--> sensors6
    sensors6 --(x, y, z, phi, theta, psi, p, q, r, a)--> observer6,  sensors6 --(x_m, y_m)--> guidance6
    guidance6 --(pos_d, rate_d, acc_d)--> controller6,  sensors6 --(pose, p, q, r)--> controller6
    sensors6 --(u_m, v_m, w_m)--> controller6   or   observer6 --(u_hat, v_hat, w_hat)--> controller6
    controller6 --(tau, six components)--> plant6

Gauss-Seidel order plant6, sensors6, observer6, guidance6, controller6: the timing of the in-process
6-DOF loop, which the co-simulation reproduces bit for bit (tested).
"""
from __future__ import annotations

import numpy as np

from auvcosim.models import controllers as ctl
from auvcosim.models import sensors6 as s6
from auvcosim.models.control6 import DESIRED6_NAMES
from auvcosim.models.integration import METHOD_CODES
from auvcosim.models.npsauv6 import SIXDOF_PARAMETER_SETS, Plant6
from auvcosim.orchestrator.cosim.master import Algorithm, Component, Connection, CoSimulation, Experiment, System
from auvcosim.orchestrator.cosim.watchdog import run_watched

from .auv_system import ensure_fmus
from .closed_loop6 import Mission6Config, Mission6Result, mission6_indices, signal_names

FMU6_NAMES = ("plant6", "sensors6", "observer6", "guidance6", "controller6")
ORDER6 = FMU6_NAMES
_DOF = ("surge", "sway", "heave", "roll", "pitch", "yaw")
_CHANNELS = ("x", "y", "psi", "u", "v", "r", "ax", "ay", "az")
_ADDED = ("z", "phi", "theta", "w", "p", "q")
_STATE = s6.TRUTH6_NAMES[:12]
#: The FMU variables of the 18 desired values (guidance6 outputs = controller6 inputs), DESIRED6_NAMES order.
DESIRED_VARIABLES = tuple(f"{v}_{k}" for v in ("pos_d", "rate_d", "acc_d") for k in _DOF)


def _vector(prefix: str, values) -> dict:
    return {f"{prefix}[{i + 1}]": float(v) for i, v in enumerate(values)}


def component_parameters6(cfg: Mission6Config) -> dict:
    """{fmu name: {variable: value}} realising ``cfg``."""
    x0 = cfg.initial_state
    integ = cfg.integrator
    plant = {"parameter_set": SIXDOF_PARAMETER_SETS.index(cfg.parameter_set),
             "plant": list(Plant6).index(cfg.plant), "integration_method": METHOD_CODES.index(integ.method),
             "max_step": integ.max_step, "rtol": integ.rtol, "atol": integ.atol}
    plant.update({f"{n}0": float(v) for n, v in zip(_STATE, x0)})
    sp, sc = cfg.sensors.planar, cfg.sensors
    sensors = {f"bound_{c}": getattr(sp, f"bound_{c}") for c in _CHANNELS}
    sensors.update({f"enable_{c}": bool(getattr(sp, f"enable_{c}")) for c in _CHANNELS})
    sensors.update({f"bound_{c}": getattr(sc, f"bound_{c}") for c in _ADDED})
    sensors.update(noise_enabled=bool(sp.noise_enabled), enable_added=bool(sc.enable_added), seed=int(sp.seed),
                   sample_period=sp.sample_period, r_a_x=sp.r_a[0], r_a_y=sp.r_a[1], r_a_z=sp.r_a[2], g=sp.g)
    gains, kal = cfg.observer_gains, cfg.kalman
    observer = {"method": cfg.observer.method, "T": gains.T, "r_a_x": sp.r_a[0], "r_a_y": sp.r_a[1],
                "r_a_z": sp.r_a[2], "g": sp.g, "u_hat0": x0[6], "v_hat0": x0[7], "w_hat0": x0[8],
                "x_hat0": x0[0], "y_hat0": x0[1], "z_hat0": x0[2]}
    for name, mat in (("K10", gains.K10_m), ("K20", gains.K20_m), ("K00", gains.K00_m), ("Q", kal.Q_m),
                      ("R", kal.R_m), ("P0", kal.P0_m)):
        if np.count_nonzero(mat - np.diag(np.diag(mat))):
            raise ValueError(f"the observer FMU takes diagonal {name} only, got {mat.tolist()}")
        observer.update(_vector(name, np.diag(mat)))
    gp = cfg.guidance()
    wps = np.array(gp.waypoints)
    guidance = {"n_waypoints": len(wps), "u_c": gp.u_c, "v_c": gp.v_c, "rho0": gp.rho0, "theta_max": gp.theta_max,
                "psi0": x0[5], "u0": x0[6], "v0": x0[7], "z0": x0[2], "theta0": x0[4]}
    for k, axis in enumerate("xyz"):
        guidance.update(_vector(f"wp_{axis}", wps[:, k]))
    c = cfg.controller
    controller = {"law": ctl.LAW_CODES.index(c.law), "adaptive": bool(c.adaptive),
                  "parameter_set": SIXDOF_PARAMETER_SETS.index(cfg.parameter_set),
                  "dcal_paper_gains": c.K_p is None and c.K_d is None,
                  "modification": ctl.MODIFICATION_CODES.index(c.modification), "mod_gain": c.mod_gain,
                  "theta_bar_is_theta0": c.array("theta_bar") is None}
    controller.update({f"position_{d}": bool(b) for d, b in zip(_DOF, c.position)})
    controller.update(_vector("Lambda", _lambda_given(c)))
    controller.update(_vector("K_D", c.array("K_D")))
    controller.update(_vector("K_f", c.array("K_f")))
    if c.K_p is not None or c.K_d is not None:
        controller.update(_vector("K_p", _masked_kp(c)))
        controller.update(_vector("K_d", c.array("K_d")))
    n = cfg.structure.size
    controller.update(_vector("Gamma", c.gamma(n)))
    controller.update(_vector("theta0", cfg.initial_theta()))
    if c.array("theta_bar") is not None:
        controller.update(_vector("theta_bar", c.array("theta_bar")))
    return {"plant6": plant, "sensors6": sensors, "observer6": observer, "guidance6": guidance,
            "controller6": controller}


def _lambda_given(c) -> np.ndarray:
    """Lambda as given (the configuration stores it masked to the position rows; the FMU masks again)."""
    lam = np.array(np.broadcast_to(np.asarray(c.Lambda, dtype=float), (6,)))
    return lam


def _masked_kp(c) -> np.ndarray:
    return np.array(np.broadcast_to(np.asarray(c.K_p, dtype=float), (6,))) if c.K_p is not None else \
        _lambda_given(c) * c.array("K_D")


def connections6(use_observer: bool) -> tuple[Connection, ...]:
    conns = [Connection(("plant6", n), ("sensors6", n)) for n in s6.TRUTH6_NAMES]
    conns += [Connection(("sensors6", n), ("observer6", n))
              for n in ("x_m", "y_m", "z_m", "phi_m", "theta_m", "psi_m", "p_m", "q_m", "r_m", "ax_m", "ay_m", "az_m")]
    conns += [Connection(("sensors6", n), ("guidance6", n)) for n in ("x_m", "y_m")]
    conns += [Connection(("guidance6", n), ("controller6", n)) for n in DESIRED_VARIABLES]
    conns += [Connection(("sensors6", n), ("controller6", n))
              for n in ("x_m", "y_m", "z_m", "phi_m", "theta_m", "psi_m", "p_m", "q_m", "r_m")]
    if use_observer:
        conns += [Connection(("observer6", f"{c}_hat"), ("controller6", f"{c}_m")) for c in "uvw"]
    else:
        conns += [Connection(("sensors6", f"{c}_m"), ("controller6", f"{c}_m")) for c in "uvw"]
    conns += [Connection(("controller6", f"tau_{n}"), ("plant6", f"tau_{n}")) for n in "XYZKMN"]
    return tuple(conns)


def auv_system6(cfg: Mission6Config, fmus: dict) -> System:
    """The five-FMU 6-DOF :class:`System` for ``cfg``; ``fmus`` maps FMU name -> .fmu path."""
    params = component_parameters6(cfg)
    comps = tuple(Component(name, str(fmus[name]), params[name]) for name in FMU6_NAMES)
    return System(comps, connections6(cfg.use_observer), ORDER6)


def signal_map6(n_theta: int) -> dict:
    """in-process signal name (:func:`.closed_loop6.signal_names`) -> (instance, variable)."""
    out = {n: ("plant6", n) for n in s6.TRUTH6_NAMES}
    out.update({n: ("sensors6", n) for n in s6.MEASUREMENT6_NAMES})
    out.update({name: ("guidance6", var) for name, var in zip(DESIRED6_NAMES, DESIRED_VARIABLES)})
    out.update({"wp_index": ("guidance6", "wp_index"), "finished": ("guidance6", "finished")})
    out.update({f"tau_{n}": ("controller6", f"tau_{n}") for n in "XYZKMN"})
    out.update({f"theta_hat{i}": ("controller6", f"theta_hat[{i}]") for i in range(1, n_theta + 1)})
    out.update({n: ("observer6", n) for n in ("u_hat", "v_hat", "w_hat", "x_hat", "y_hat", "z_hat")})
    return out


def run_cosim6(cfg: Mission6Config, fmus: dict | None = None, algorithm=Algorithm.GAUSS_SEIDEL,
               progress=None, step_timeout: float | None = None, **experiment) -> tuple[Mission6Result, object]:
    """Run ``cfg`` through the five 6-DOF FMUs. Returns (Mission6Result with the in-process signal
    names, the raw :class:`CosimResult`)."""
    fmus = fmus or ensure_fmus()
    system = auv_system6(cfg, fmus)
    names = signal_names(cfg.structure)[1:]
    smap = signal_map6(cfg.structure.size)
    record = tuple(smap[n] for n in names)
    exp = Experiment(stop_time=cfg.duration, step_size=cfg.step, algorithm=algorithm, record=record, **experiment)
    if step_timeout is not None:      # a hung FMU costs only this run (status 'timeout', named)
        raw = run_watched(system, exp, step_timeout, progress=progress)
    else:
        raw = CoSimulation(system).run(exp, progress=progress)
    sig = {"t": raw.time}
    for name, (inst, var) in zip(names, record):
        sig[name] = raw[f"{inst}.{var}"]
    indices = mission6_indices(sig) if raw.status == "ok" else {}
    return Mission6Result(cfg, sig, indices, raw.wall_time), raw
