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

import functools
import json
import os
import zipfile
from pathlib import Path

import numpy as np

from auvcosim.fmus.record import BUILD_RECORD
from auvcosim.models import controllers as ctl
from auvcosim.models import sensors6 as s6
from auvcosim.models.integration import METHOD_CODES
from auvcosim.models.npsauv6 import SIXDOF_PARAMETER_SETS, Plant6
from auvcosim.models.params import PARAMETER_SET_NAMES
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.master import (
    Algorithm,
    Component,
    CosimResult,
    CoSimulation,
    Experiment,
    RunStatus,
    System,
    read_interface,
)
from auvcosim.orchestrator.cosim.watchdog import run_watched

from .layout import CHANNELS, DOF_NAMES, LAYOUTS, PLANAR, ROLES, Layout, layout_of
from .mission import MissionResult

#: The 3-DOF system's FMUs, in the Gauss-Seidel order (the 6-DOF ones: ``layout.SPATIAL.fmus``).
FMU_NAMES = PLANAR.fmus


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


def vector_parameters(prefix: str, values) -> dict:
    """``{prefix[1]: v1, prefix[2]: v2, ...}``: an array parameter of an FMU, element by element."""
    return {f"{prefix}[{i + 1}]": float(v) for i, v in enumerate(values)}


def _observer_parameters(cfg, r_a, g, v0, x0) -> dict:
    """The observer FMU's parameters (both DOF sets): method, gains (diagonal only), lever arm, start."""
    gains, kal = cfg.observer_gains, cfg.kalman
    out = {"method": cfg.observer.method, "T": gains.T, "r_a_x": r_a[0], "r_a_y": r_a[1], "r_a_z": r_a[2], "g": g}
    out.update({f"{c}_hat0": v for c, v in zip("uvw", v0)})
    out.update({f"{c}_hat0": v for c, v in zip("xyz", x0)})
    for name, mat in (("K10", gains.K10_m), ("K20", gains.K20_m), ("K00", gains.K00_m), ("Q", kal.Q_m),
                      ("R", kal.R_m), ("P0", kal.P0_m)):
        if np.count_nonzero(mat - np.diag(np.diag(mat))):
            raise ValueError(f"the observer FMU takes diagonal {name} only, got {mat.tolist()}")
        out.update(vector_parameters(name, np.diag(mat)))
    return out


def _sensor_parameters(s) -> dict:
    """The 3-DOF sensor block's parameters (also the planar channels of the 6-DOF block)."""
    out = {f"bound_{c}": getattr(s, f"bound_{c}") for c in CHANNELS}
    out.update({f"enable_{c}": bool(getattr(s, f"enable_{c}")) for c in CHANNELS})
    out.update(noise_enabled=bool(s.noise_enabled), seed=int(s.seed), sample_period=s.sample_period,
               r_a_x=s.r_a[0], r_a_y=s.r_a[1], r_a_z=s.r_a[2], g=s.g)
    return out


def _controller_common(c) -> dict:
    return {"law": ctl.LAW_CODES.index(c.law), "adaptive": bool(c.adaptive),
            "dcal_paper_gains": c.K_p is None and c.K_d is None,
            "modification": ctl.MODIFICATION_CODES.index(c.modification), "mod_gain": c.mod_gain,
            "theta_bar_is_theta0": c.array("theta_bar") is None}


def _theta_parameters(c, theta0) -> dict:
    out = vector_parameters("theta0", theta0)
    if c.array("theta_bar") is not None:
        out.update(vector_parameters("theta_bar", c.array("theta_bar")))
    return out


def _integrator(integ) -> dict:
    return {"integration_method": METHOD_CODES.index(integ.method), "max_step": integ.max_step,
            "rtol": integ.rtol, "atol": integ.atol}


def _parameters3(cfg) -> dict:
    x0 = cfg.initial_state
    plant = {"parameter_set": PARAMETER_SET_NAMES.index(cfg.parameter_set),
             **{f"{n}0": x0[i] for i, n in enumerate(PLANAR.state_names)}, **_integrator(cfg.integrator)}
    s = cfg.sensors
    observer = _observer_parameters(cfg, s.r_a, s.g, (x0[3], x0[4]), (x0[0], x0[1]))
    wps = cfg.guidance().waypoint_array
    guidance = {"n_waypoints": len(wps), "u_c": cfg.u_c, "v_c": cfg.v_c, "rho0": cfg.rho0,
                "psi0": x0[2], "u0": x0[3], "v0": x0[4]}
    guidance.update(vector_parameters("wp_x", wps[:, 0]))
    guidance.update(vector_parameters("wp_y", wps[:, 1]))
    c = cfg.controller
    controller = _controller_common(c)
    for name in ("Lambda", "K_D", "K_p", "K_d", "K_f", "Gamma"):
        controller.update(vector_parameters(name, c.array(name)))
    controller.update(_theta_parameters(c, cfg.initial_theta()))
    return {"plant": plant, "sensors": _sensor_parameters(s), "observer": observer, "guidance": guidance,
            "controller": controller}


def _parameters6(cfg) -> dict:
    x0 = cfg.initial_state
    lay = LAYOUTS[6]
    plant = {"parameter_set": SIXDOF_PARAMETER_SETS.index(cfg.parameter_set), "plant": list(Plant6).index(cfg.plant),
             **_integrator(cfg.integrator), **{f"{n}0": float(v) for n, v in zip(lay.state_names, x0)}}
    sp, sc = cfg.sensors.planar, cfg.sensors
    sensors = _sensor_parameters(sp)
    sensors.update({f"bound_{c}": getattr(sc, f"bound_{c}") for c in s6.ADDED_CHANNELS})
    sensors["enable_added"] = bool(sc.enable_added)
    observer = _observer_parameters(cfg, sp.r_a, sp.g, (x0[6], x0[7], x0[8]), (x0[0], x0[1], x0[2]))
    gp = cfg.guidance()
    wps = np.array(gp.waypoints)
    guidance = {"n_waypoints": len(wps), "u_c": gp.u_c, "v_c": gp.v_c, "rho0": gp.rho0, "theta_max": gp.theta_max,
                "psi0": x0[5], "u0": x0[6], "v0": x0[7], "z0": x0[2], "theta0": x0[4]}
    for k, axis in enumerate("xyz"):
        guidance.update(vector_parameters(f"wp_{axis}", wps[:, k]))
    c = cfg.controller
    controller = _controller_common(c)
    controller["parameter_set"] = SIXDOF_PARAMETER_SETS.index(cfg.parameter_set)
    controller.update({f"position_{d}": bool(b) for d, b in zip(DOF_NAMES, c.position)})
    # The FMU takes the gains as the configuration was given them and derives the masked arrays itself
    # (Lambda, K_p act on the position rows only): Lambda is the given diagonal (the FMU's range is
    # Lambda > 0 on every row), K_p, K_d the configuration's own arrays when DCAL's are not the paper's.
    controller.update(vector_parameters("Lambda", np.broadcast_to(np.asarray(c.Lambda, dtype=float), (6,))))
    controller.update(vector_parameters("K_D", c.array("K_D")))
    controller.update(vector_parameters("K_f", c.array("K_f")))
    if not controller["dcal_paper_gains"]:
        controller.update(vector_parameters("K_p", c.array("K_p")))
        controller.update(vector_parameters("K_d", c.array("K_d")))
    controller.update(vector_parameters("Gamma", c.gamma(cfg.structure.size)))
    controller.update(_theta_parameters(c, cfg.initial_theta()))
    return dict(zip(lay.fmus, (plant, sensors, observer, guidance, controller)))


_PARAMETERS = {3: _parameters3, 6: _parameters6}


def component_parameters(cfg) -> dict:
    """{fmu name: {variable: value}} realising ``cfg`` (either DOF set)."""
    return _PARAMETERS[cfg.dof](cfg)


def connections(use_observer: bool, layout: Layout = PLANAR) -> tuple:
    """The connections of a DOF set's five FMUs (:meth:`.layout.Layout.connections`)."""
    return layout.connections(use_observer)


def auv_system(cfg, fmus: dict) -> System:
    """The five-FMU :class:`System` for ``cfg``; ``fmus`` maps FMU name -> .fmu path (the project's FMUs;
    a system with FMUs of your own is checked by :func:`check_dof`, as the scenario runner does)."""
    lay = layout_of(cfg)
    params = component_parameters(cfg)
    comps = tuple(Component(name, str(fmus[name]), params[name]) for name in lay.fmus)
    return System(comps, lay.connections(cfg.use_observer), lay.fmus)


def _declared(fmu) -> set | None:
    try:
        return set(read_interface(fmu)[1])
    except Exception:  # noqa: BLE001 -- an unreadable FMU is reported by the master's checks
        return None


@functools.lru_cache(maxsize=None)
def _role_variables(layout: Layout, name: str) -> frozenset:
    """The variables of instance ``name`` that ``layout`` connects (with or without the observer)."""
    out = set()
    for c in layout.connections(False) + layout.connections(True):
        out.update(v for inst, v in (c.start, c.end) if inst == name)
    return frozenset(out)


def dof_problems(system: System, layout: Layout, names=None) -> list[str]:
    """Each component of ``system`` (a ``layout`` system) whose FMU belongs to another DOF set: it
    declares every variable that set connects to that role and this one does not (a 6-DOF plant's
    tau_Z, tau_K, tau_M in a 3-DOF system), or none of those this set alone connects while having all
    of the other set's (a 3-DOF plant in a 6-DOF system, which the master's connection check would
    report as missing variables without saying why). ``names``: only these instances (default: all)."""
    problems = []
    for other in LAYOUTS.values():
        if other is layout:
            continue
        for role, name in zip(ROLES, layout.fmus):
            if names is not None and name not in names:
                continue
            try:
                comp = system.component(name)
            except KeyError:
                continue
            mine, theirs = _role_variables(layout, name), _role_variables(other, other.instance(role))
            extra, missing = sorted(theirs - mine), sorted(mine - theirs)
            declared = _declared(comp.fmu)
            if declared is None:
                continue
            if extra and set(extra) <= declared:
                why = f"it has {', '.join(extra)}, variables of the {other.dof}-DOF {role}"
            elif missing and not set(missing) & declared and theirs <= declared:
                why = f"it lacks {', '.join(missing)}, variables of the {layout.dof}-DOF {role}"
            else:
                continue
            problems.append(f"{name}: {comp.fmu!r} is a {other.dof}-DOF {role} FMU ({why}), but this is the "
                            f"{layout.dof}-DOF system: use a {layout.dof}-DOF {role} FMU, or a {other.dof}-DOF "
                            f"mission ([vehicle] dof = {other.dof})")
    return problems


def check_dof(system: System, layout: Layout, names=None) -> None:
    """Raise a ConfigurationError naming every FMU of the other DOF set in ``system`` (:func:`dof_problems`)."""
    problems = dof_problems(system, layout, names)
    if problems:
        raise ConfigurationError(problems, f"{layout.dof}-DOF system")


def signals_and_indices(res: CosimResult, cfg=None) -> tuple[dict, dict]:
    """The mission signals found in a co-simulation result (in-process names, ``"t"`` first) and their
    indices -- ``{}`` unless the run ended ``ok`` with the signals of the indices
    (:attr:`.layout.Layout.index_signals`) recorded and more than one row (a controller FMU of your own
    has no theta_hat: its indices count). ``cfg`` (default: a 3-DOF mission) gives the DOF layout and the
    number of estimates. The one path from a result to signals and indices (run_cosim, the runner, the
    sweep, the comparison)."""
    sig = {"t": res.time}
    for name, key in mission_columns(cfg).items():
        if key in res.names:
            sig[name] = res[key]
    return sig, indices_of(sig, res.status, cfg)


def _layout(cfg):
    return layout_of(cfg) if cfg is not None else PLANAR


def mission_columns(cfg=None) -> dict:
    """{signal: 'instance.variable'} of every recorded mission signal of ``cfg`` but ``t``, in the layout's
    order (default: a 3-DOF mission with the 3-DOF estimates)."""
    lay = _layout(cfg)
    n_theta = cfg.n_theta if cfg is not None else len(ctl.STATE_NAMES)
    smap = lay.signal_map(n_theta)
    return {name: "{}.{}".format(*smap[name]) for name in lay.signal_names(n_theta)[1:]}


def index_columns(cfg=None) -> dict:
    """The :func:`mission_columns` the indices of ``cfg`` are computed from: what a sweep's run sends back
    (``sweep_task``)."""
    columns = mission_columns(cfg)
    return {n: columns[n] for n in _layout(cfg).index_signals}


def indices_of(sig: dict, status, cfg=None) -> dict:
    """The indices of signals ``sig`` (in-process names, ``"t"`` first) of a run that ended with ``status``:
    ``{}`` unless it ended ``ok`` with every signal of the indices and more than one row."""
    lay = _layout(cfg)
    complete = all(n in sig for n in lay.index_signals) and status == RunStatus.OK and len(sig["t"]) > 1
    return lay.indices(sig) if complete else {}


def run_cosim(cfg, fmus: dict | None = None, algorithm=Algorithm.GAUSS_SEIDEL,
              progress=None, step_timeout: float | None = None, **experiment) -> tuple[MissionResult, object]:
    """Run ``cfg`` (either DOF set) through its five FMUs. Returns (MissionResult with the in-process
    signal names, the raw :class:`CosimResult`). ``experiment`` passes extra Experiment fields (bounds, ...)."""
    fmus = fmus or ensure_fmus()
    system = auv_system(cfg, fmus)
    record = layout_of(cfg).record(cfg.n_theta)
    exp = Experiment(stop_time=cfg.duration, step_size=cfg.step, algorithm=algorithm, record=record, **experiment)
    if step_timeout is not None:      # a hung FMU costs only this run (status 'timeout', named)
        raw = run_watched(system, exp, step_timeout, progress=progress)
    else:
        raw = CoSimulation(system).run(exp, progress=progress)
    sig, indices = signals_and_indices(raw, cfg)
    return MissionResult(cfg, sig, indices, raw.wall_time), raw
