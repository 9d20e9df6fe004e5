"""The AUV system of five FMUs, described for the generic master, from a :class:`MissionConfig`.

``auv_system(cfg, fmu_dir)`` maps every choice of a mission onto FMU parameters and wires

    plant --(x, y, psi, u, v, r, u', v', r')--> sensors
    sensors --(x_m, y_m, psi_m, r_m, a_m)--> observer,  sensors --(x_m, y_m)--> guidance
    guidance --(psi_d .. vdot_d)--> controller,  sensors --(psi_m, r_m)--> controller
    sensors --(u_m, v_m)--> controller   or   observer --(u_hat, v_hat)--> controller
    controller --(tau)--> plant

with the Gauss-Seidel order plant, sensors, observer, guidance, controller -- the timing of the
in-process loop (``closed_loop``), which the co-simulation reproduces bit for bit.
"""
from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path

import numpy as np

from auvcosim.fmus.record import BUILD_RECORD
from auvcosim.models import controllers as ctl
from auvcosim.models.integration import METHOD_CODES
from auvcosim.models.params import PARAMETER_SET_NAMES
from auvcosim.models.sensors import MEASUREMENT_NAMES, TRUTH_NAMES
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.master import (
    Algorithm,
    Component,
    Connection,
    CosimResult,
    CoSimulation,
    Experiment,
    RunStatus,
    System,
)
from auvcosim.orchestrator.cosim.watchdog import run_watched

from .closed_loop import INDEX_SIGNALS, SIGNALS, MissionConfig, MissionResult, mission_indices

FMU_NAMES = ("plant", "sensors", "observer", "guidance", "controller")
ORDER = FMU_NAMES


def default_fmu_dir() -> Path:
    """Where built FMUs live: $AUVCOSIM_FMU_DIR, else $XDG_CACHE_HOME/auv-cosim/fmus (~/.cache/...)."""
    env = os.environ.get("AUVCOSIM_FMU_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "auv-cosim" / "fmus"


def ensure_fmus(fmu_dir=None, force: bool = False, fmi: int = 2) -> dict:
    """Build every FMU folder of fmus/ (the five 3-DOF blocks, the reference FMU, the five 6-DOF blocks)
    for FMI ``fmi`` (2 or 3) if missing or stale; return {name: path}.

    FMI 2.0 builds go into ``fmu_dir`` (default :func:`default_fmu_dir`), FMI 3.0 builds into its
    sub-folder ``fmi3/`` (same file names), so one FMU folder caches both standards."""
    # Deliberately lazy: pythonfmu's builder stays out of processes that only run FMUs (pool workers,
    # watchdog and endurance children): with it loaded, the endurance test's child aborted at exit (glibc:
    # "corrupted double-linked list") after 1000 instantiate/free cycles.
    from auvcosim.fmus.build import build_all

    fmu_dir = Path(fmu_dir) if fmu_dir is not None else default_fmu_dir()
    scenario_built = scenario_builds(fmu_dir)
    if scenario_built and not force:
        raise ConfigurationError(
            [f"{fmu_dir / name}.fmu was built for scenario {sc!r} (build-fmus --scenario); the default FMUs "
             "would replace it: use another folder (--fmu-dir), or build-fmus --force to replace it"
             for name, sc in sorted(scenario_built.items())], "FMU folder")
    paths = build_all(fmu_dir if fmi == 2 else fmu_dir / "fmi3", force=force, fmi=fmi)
    return {p.stem: p for p in paths}


def scenario_builds(fmu_dir) -> dict:
    """{FMU name: scenario} of the FMUs in ``fmu_dir`` that ``build-fmus --scenario`` built (their build
    record names the scenario)."""
    found = {}
    for fmu in sorted(Path(fmu_dir).glob("*.fmu")) if Path(fmu_dir).is_dir() else ():
        try:
            with zipfile.ZipFile(fmu) as zf:
                record = json.loads(zf.read(BUILD_RECORD))
        except (OSError, KeyError, ValueError, zipfile.BadZipFile):
            continue
        if isinstance(record, dict) and record.get("scenario") is not None:
            found[fmu.stem] = record["scenario"]
    return found


def _vector(prefix: str, values) -> dict:
    return {f"{prefix}[{i + 1}]": float(v) for i, v in enumerate(values)}


def component_parameters(cfg: MissionConfig) -> dict:
    """{fmu name: {variable: value}} realising ``cfg``."""
    x0 = cfg.initial_state
    integ = cfg.integrator
    plant = {"parameter_set": PARAMETER_SET_NAMES.index(cfg.parameter_set),
             "x0": x0[0], "y0": x0[1], "psi0": x0[2], "u0": x0[3], "v0": x0[4], "r0": x0[5],
             "integration_method": METHOD_CODES.index(integ.method), "max_step": integ.max_step,
             "rtol": integ.rtol, "atol": integ.atol}
    s = cfg.sensors
    chans = ("x", "y", "psi", "u", "v", "r", "ax", "ay", "az")
    sensors = {f"bound_{c}": getattr(s, f"bound_{c}") for c in chans}
    sensors.update({f"enable_{c}": bool(getattr(s, f"enable_{c}")) for c in chans})
    sensors.update(noise_enabled=bool(s.noise_enabled), seed=int(s.seed), sample_period=s.sample_period,
                   r_a_x=s.r_a[0], r_a_y=s.r_a[1], r_a_z=s.r_a[2], g=s.g)
    gains, kal = cfg.observer_gains, cfg.kalman
    observer = {"method": cfg.observer.method, "T": gains.T, "r_a_x": s.r_a[0], "r_a_y": s.r_a[1],
                "r_a_z": s.r_a[2], "g": s.g, "u_hat0": x0[3], "v_hat0": x0[4], "x_hat0": x0[0], "y_hat0": x0[1]}
    for name, mat in (("K10", gains.K10_m), ("K20", gains.K20_m), ("K00", gains.K00_m), ("Q", kal.Q_m),
                      ("R", kal.R_m), ("P0", kal.P0_m)):
        if np.count_nonzero(mat - np.diag(np.diag(mat))):
            raise ValueError(f"the observer FMU takes diagonal {name} only, got {mat.tolist()}")
        observer.update(_vector(name, np.diag(mat)))
    wps = cfg.guidance().waypoint_array
    guidance = {"n_waypoints": len(wps), "u_c": cfg.u_c, "v_c": cfg.v_c, "rho0": cfg.rho0,
                "psi0": x0[2], "u0": x0[3], "v0": x0[4]}
    guidance.update(_vector("wp_x", wps[:, 0]))
    guidance.update(_vector("wp_y", wps[:, 1]))
    c = cfg.controller
    controller = {"law": ctl.LAW_CODES.index(c.law), "adaptive": bool(c.adaptive),
                  "dcal_paper_gains": c.K_p is None and c.K_d is None,
                  "modification": ctl.MODIFICATION_CODES.index(c.modification), "mod_gain": c.mod_gain,
                  "theta_bar_is_theta0": c.array("theta_bar") is None}
    for name in ("Lambda", "K_D", "K_p", "K_d", "K_f", "Gamma"):
        controller.update(_vector(name, c.array(name)))
    controller.update(_vector("theta0", cfg.initial_theta()))
    if c.array("theta_bar") is not None:
        controller.update(_vector("theta_bar", c.array("theta_bar")))
    return {"plant": plant, "sensors": sensors, "observer": observer, "guidance": guidance, "controller": controller}


def connections(use_observer: bool) -> tuple[Connection, ...]:
    conns = [Connection(("plant", n), ("sensors", n)) for n in TRUTH_NAMES]
    conns += [Connection(("sensors", n), ("observer", n)) for n in ("x_m", "y_m", "psi_m", "r_m", "ax_m", "ay_m", "az_m")]
    conns += [Connection(("sensors", n), ("guidance", n)) for n in ("x_m", "y_m")]
    conns += [Connection(("guidance", n), ("controller", n)) for n in ctl.DESIRED_NAMES]
    conns += [Connection(("sensors", n), ("controller", n)) for n in ("psi_m", "r_m")]
    if use_observer:
        conns += [Connection(("observer", "u_hat"), ("controller", "u_m")),
                  Connection(("observer", "v_hat"), ("controller", "v_m"))]
    else:
        conns += [Connection(("sensors", n), ("controller", n)) for n in ("u_m", "v_m")]
    conns += [Connection(("controller", n), ("plant", n)) for n in ("tau_X", "tau_Y", "tau_N")]
    return tuple(conns)


def auv_system(cfg: MissionConfig, fmus: dict) -> System:
    """The five-FMU :class:`System` for ``cfg``; ``fmus`` maps FMU name -> .fmu path."""
    params = component_parameters(cfg)
    comps = tuple(Component(name, str(fmus[name]), params[name]) for name in FMU_NAMES)
    return System(comps, connections(cfg.use_observer), ORDER)


#: in-process signal name -> (instance, variable) in the co-simulation
SIGNAL_MAP = {
    **{n: ("plant", n) for n in TRUTH_NAMES},
    **{n: ("sensors", n) for n in MEASUREMENT_NAMES},
    **{n: ("guidance", n) for n in ctl.DESIRED_NAMES + ("wp_index", "finished")},
    **{n: ("controller", n) for n in ("tau_X", "tau_Y", "tau_N")},
    **{f"theta_hat{i}": ("controller", f"theta_hat[{i}]") for i in range(1, 9)},
    **{n: ("observer", n) for n in ("u_hat", "v_hat", "x_hat", "y_hat")},
}


def signals_and_indices(res: CosimResult) -> tuple[dict, dict]:
    """The mission signals found in a co-simulation result (in-process names, ``"t"`` first) and their
    J indices -- ``{}`` unless the run ended ``ok`` with the signals of the indices (:data:`INDEX_SIGNALS`)
    recorded and more than one row (a controller FMU of your own has no theta_hat: its indices count).
    The one path from a result to signals and indices (run_cosim, the runner, the sweep)."""
    sig = {"t": res.time}
    for name in SIGNALS[1:]:
        key = "{}.{}".format(*SIGNAL_MAP[name])
        if key in res.names:
            sig[name] = res[key]
    complete = all(n in sig for n in INDEX_SIGNALS) and res.status == RunStatus.OK and len(res.time) > 1
    return sig, (mission_indices(sig) if complete else {})


def run_cosim(cfg: MissionConfig, fmus: dict | None = None, algorithm=Algorithm.GAUSS_SEIDEL,
              progress=None, step_timeout: float | None = None, **experiment) -> tuple[MissionResult, object]:
    """Run ``cfg`` through the five FMUs. Returns (MissionResult with the in-process signal names,
    the raw :class:`CosimResult`). ``experiment`` passes extra Experiment fields (bounds, ...)."""
    fmus = fmus or ensure_fmus()
    system = auv_system(cfg, fmus)
    record = tuple(SIGNAL_MAP[n] for n in SIGNALS[1:])
    exp = Experiment(stop_time=cfg.duration, step_size=cfg.step, algorithm=algorithm, record=record, **experiment)
    if step_timeout is not None:      # a hung FMU costs only this run (status 'timeout', named)
        raw = run_watched(system, exp, step_timeout, progress=progress)
    else:
        raw = CoSimulation(system).run(exp, progress=progress)
    sig, indices = signals_and_indices(raw)
    return MissionResult(cfg, sig, indices, raw.wall_time), raw
