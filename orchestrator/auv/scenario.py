"""Scenario files (TOML): everything one co-simulation run needs, validated in one pass, for both DOF sets.

Example (every key optional; the defaults are the documented default mission)::

    name = "dcal-noise"
    [vehicle]
    dof = 3                            # 3 (the paper's planar system) | 6 (the 6-DOF system)
    parameter_set = "paper"            # 3 DOF: "paper" | "healey_lienard"; 6 DOF: also "npsauv_6dof" (default)
    initial_state = [0, 0, 0, 0, 0, 0] # x, y, psi, u, v, r (6 DOF: x, y, z, phi, theta, psi, u, v, w, p, q, r)
    [controller]
    law = "dcal"                       # "asb" | "dcal" | "pd" (PD baseline: tau = -K_D s)
    adaptive = true
    theta0_factor = 0.5                # or theta0 = [8 numbers] (6 DOF: one per parameter of the set)
    Lambda = 0.1                       # a scalar or one number per DOF (3, or 6 with dof = 6)
    K_D = 5000.0
    Gamma = 100.0                      # scalar or 8 numbers (6 DOF: one per parameter of the set)
    modification = "none"              # "none" | "sigma" | "e1"
    mod_gain = 0.0
    [guidance]
    waypoints = [[0, 0], [100, 0], [150, 100]]   # 6 DOF: [x, y, z] with z the depth (down) [m]
    u_c = 1.0
    v_c = 0.0
    rho0 = 10.0
    [noise]
    enabled = true
    seed = 0
    psi_deg = 1.0                      # bounds of (50)-(54)
    u = 0.1
    v = 0.1
    r_deg_s = 0.1
    position = 0.0                     # +-m on x and y
    [observer]
    method = "nonlinear"               # "nonlinear" | "kalman" | "acc-filter"
    use = false                        # controller uses u^, v^ instead of measured u, v
    [run]
    duration = 400.0
    step = 0.5
    algorithm = "gauss-seidel"         # or "jacobi"
    record = ["plant.x", "controller.tau_N"]   # default: the mission signals
    [run.bounds]                       # divergence: stop when |value| exceeds the bound
    "controller.theta_hat[3]" = 1e6
    [components.controller]            # swap a component for your own FMU (one line)
    fmu = "my_controller.fmu"
    parameters = { law = 1 }           # replaces the default parameters of that component
    [link.command]                     # a network link between two blocks (any name; see docs/scenarios.md)
    from = "controller"                # a block, or "block.variable" for one output
    to = "plant"                       # a block, or "block.variable" for one input
    delay_steps = 1                    # transport delay [communication steps]
    jitter_probability = 0.0           # chance of a sample arriving 1..jitter_max_steps further steps late
    jitter_max_steps = 0
    drop_rate = 0.0                    # chance of a sample being lost (the input holds its last value)
    seed = 0                           # the link's random stream

With ``dof = 6`` the system is the 6-DOF one (instances plant6, sensors6, observer6, guidance6,
controller6; ``[components.<instance>]`` names them) and these keys exist besides::

    [vehicle]
    plant = "appendix_a"               # "appendix_a" (the controllers' model) | "healey_lienard" (the true vehicle)
    [guidance]
    theta_max_deg = 15.0               # largest pitch reference [deg]
    [noise]
    z = 0.1                            # bounds of the added channels: depth [m], roll and pitch [deg],
    phi_deg = 0.5                      # heave speed [m/s], roll and pitch rates [deg/s]
    theta_deg = 0.5
    w = 0.1
    p_deg_s = 0.1
    q_deg_s = 0.1
    added = true                       # noise on the added channels too (when enabled)

The 6-DOF defaults are the 6-DOF study's diving-and-steering mission (:mod:`.mission`). A 3-DOF file
means what it always meant. Unknown sections or keys, keys of the other DOF set, wrong types and invalid
values are all reported at once, each under its section.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from auvcosim.models import control6 as c6
from auvcosim.models import controllers as ctl
from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6
from auvcosim.models.errors import ParameterError
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.system import Algorithm, LinkEffect, System
from auvcosim.orchestrator.cosim.tomlfile import read_toml

from .layout import DOF_CHOICES, LAYOUTS
from .mission import MISSION_CLASSES, MissionConfig

_NUM = (int, float)
# section -> key -> accepted Python types (a tuple) or "list" for lists of numbers
SCHEMA = {
    "": {"name": (str,), "description": (str,)},
    "vehicle": {"dof": (int,), "parameter_set": (str,), "plant": (str,), "initial_state": "list"},
    "controller": {"law": (str,), "adaptive": (bool,), "theta0_factor": _NUM, "theta0": "list",
                   "Lambda": "num_or_list", "K_D": "num_or_list", "K_p": "num_or_list", "K_d": "num_or_list",
                   "K_f": "num_or_list", "Gamma": "num_or_list", "modification": (str,), "mod_gain": _NUM,
                   "theta_bar": "list"},
    "guidance": {"waypoints": "points", "u_c": _NUM, "v_c": _NUM, "rho0": _NUM, "theta_max_deg": _NUM},
    "noise": {"enabled": (bool,), "seed": (int,), "psi_deg": _NUM, "u": _NUM, "v": _NUM, "r_deg_s": _NUM,
              "position": _NUM, "accel": _NUM, "r_a": "list", "z": _NUM, "phi_deg": _NUM, "theta_deg": _NUM,
              "w": _NUM, "p_deg_s": _NUM, "q_deg_s": _NUM, "added": (bool,)},
    "observer": {"method": (str,), "use": (bool,)},
    "run": {"duration": _NUM, "step": _NUM, "algorithm": (str,), "record": "strings", "bounds": "bounds"},
    "components": {},
    # the keys of every [link.NAME] table (see "Link effects" below)
    "link": {"from": (str,), "to": (str,), "delay_steps": (int,), "jitter_probability": _NUM,
             "jitter_max_steps": (int,), "drop_rate": _NUM, "seed": (int,)},
}
#: The keys only a 6-DOF scenario has ({section: keys}).
SIXDOF_KEYS = {"vehicle": ("plant",), "guidance": ("theta_max_deg",),
               "noise": ("z", "phi_deg", "theta_deg", "w", "p_deg_s", "q_deg_s", "added")}
#: Noise keys -> (sensor configuration field, scale to SI): the 3-DOF channels, then the 6-DOF added ones.
_DEG = math.pi / 180
NOISE_KEYS = (("psi_deg", "bound_psi", _DEG), ("u", "bound_u", 1.0), ("v", "bound_v", 1.0),
              ("r_deg_s", "bound_r", _DEG), ("position", "bound_x", 1.0), ("position", "bound_y", 1.0),
              ("accel", "bound_ax", 1.0), ("accel", "bound_ay", 1.0))
NOISE6_KEYS = (("z", "bound_z", 1.0), ("phi_deg", "bound_phi", _DEG), ("theta_deg", "bound_theta", _DEG),
               ("w", "bound_w", 1.0), ("p_deg_s", "bound_p", _DEG), ("q_deg_s", "bound_q", _DEG))
_CONTROLLER_KEYS = ("law", "adaptive", "Lambda", "K_D", "K_p", "K_d", "K_f", "Gamma", "modification", "mod_gain",
                    "theta_bar")


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the mission (a :class:`.mission.MissionConfig` or, with ``[vehicle] dof = 6``,
    a :class:`.mission.Mission6Config`) plus how to run it through the FMUs."""

    mission: object = MissionConfig()
    name: str = "default"
    description: str = ""
    algorithm: Algorithm = Algorithm.GAUSS_SEIDEL
    record: tuple | None = None                       # ((instance, variable), ...) or None = mission signals
    bounds: dict = field(default_factory=dict)        # {(instance, variable): bound}
    components: dict = field(default_factory=dict)    # {instance: (fmu path, parameters or None)}
    links: tuple = ()                                 # (LinkSpec, ...): the links with an effect


def _type_ok(value, spec) -> bool:
    isnum = lambda x: isinstance(x, _NUM) and not isinstance(x, bool)  # noqa: E731
    if spec == "list":
        return isinstance(value, list) and all(isnum(x) for x in value)
    if spec == "num_or_list":
        return isnum(value) or (isinstance(value, list) and all(isnum(x) for x in value))
    if spec == "points":
        return isinstance(value, list) and all(isinstance(p, list) and len(p) in (2, 3) and all(isnum(x) for x in p)
                                               for p in value)
    if spec == "strings":
        return isinstance(value, list) and all(isinstance(x, str) for x in value)
    if spec == "bounds":
        return isinstance(value, dict) and all(isnum(x) for x in value.values())
    if spec == _NUM:
        return isnum(value)
    return isinstance(value, spec) and not (spec == (int,) and isinstance(value, bool))


_TYPE_NAMES = {"list": "a list of numbers", "num_or_list": "a number or a list of numbers",
               "points": "a list of [x, y] pairs ([x, y, z] with dof = 6)", "strings": "a list of strings",
               "bounds": "a table of numbers"}


def _split_var(text: str, where: str, problems: list) -> tuple[str, str] | None:
    if "." not in text:
        problems.append(f"{where}: {text!r} is not 'instance.variable'")
        return None
    inst, var = text.split(".", 1)
    return inst, var


def _checked(section: str, make, problems: list):
    """``make()``, or None with its ParameterError's problems added under ``[section]``."""
    try:
        return make()
    except ParameterError as exc:
        problems.extend(f"[{section}] {p}" if section else p for p in exc.problems)
        return None


def _sections(data: dict, problems: list) -> dict:
    """{section: its table} with unknown keys and wrong types reported (and dropped)."""
    for key, value in data.items():
        if key in SCHEMA and key != "":
            continue                  # a section (one that is not a table is reported below)
        if key in SCHEMA[""]:
            if not _type_ok(value, SCHEMA[""][key]):
                problems.append(f"{key} = {value!r} must be a string")
            continue
        problems.append(f"unknown top-level key or section {key!r} (known: name, description, "
                        f"{', '.join('[' + s + ']' for s in SCHEMA if s)})")
    sec = {s: data.get(s, {}) for s in SCHEMA if s}
    for s, table in sec.items():
        if not isinstance(table, dict):
            problems.append(f"[{s}] must be a table")
            sec[s] = {}
            continue
        if s in ("components", "link"):      # tables of named tables: parsed below
            continue
        for key, value in table.items():
            spec = SCHEMA[s].get(key)
            if spec is None:
                problems.append(f"[{s}] unknown key {key!r} (known: {', '.join(sorted(SCHEMA[s]))})")
            elif not _type_ok(value, spec):
                want = _TYPE_NAMES.get(spec) if isinstance(spec, str) else " or ".join(t.__name__ for t in spec)
                problems.append(f"[{s}] {key} = {value!r} must be {want}")
    # bad types make the rest meaningless for those keys: drop them
    for s, table in sec.items():
        if s not in ("components", "link"):
            sec[s] = {k: v for k, v in table.items() if k in SCHEMA[s] and _type_ok(v, SCHEMA[s][k])}
    return sec


def _dof(veh: dict, sec: dict, problems: list) -> int:
    """The scenario's DOF set ([vehicle] dof, default 3); the 6-DOF keys of a 3-DOF file are reported."""
    dof = veh.get("dof", 3)
    if dof not in DOF_CHOICES:
        problems.append(f"[vehicle] dof = {dof!r} is not one of {list(DOF_CHOICES)}")
        return 3
    if dof == 3:
        for s, keys in SIXDOF_KEYS.items():
            problems.extend(f"[{s}] {k} needs [vehicle] dof = 6 (it is a key of the 6-DOF system)"
                            for k in keys if k in sec[s])
            for k in keys:
                sec[s].pop(k, None)
    return dof


def _vehicle(veh: dict, dof: int, kw: dict, problems: list) -> None:
    cls = MISSION_CLASSES[dof]
    for key in ("parameter_set", "plant"):   # true_theta: the 3-DOF set is looked up when used
        if key in veh and _checked("vehicle", lambda: cls(**{key: veh[key]}).true_theta(), problems) is not None:
            kw[key] = veh[key]
    if "parameter_set" in kw and "plant" in kw:
        if _checked("vehicle", lambda: cls(parameter_set=kw["parameter_set"], plant=kw["plant"]), problems) is None:
            kw.pop("plant")
    if "initial_state" in veh:
        state = tuple(float(x) for x in veh["initial_state"])
        if _checked("vehicle", lambda: cls(initial_state=state), problems) is not None:
            kw["initial_state"] = state


def _controller(con: dict, dof: int, kw: dict, problems: list) -> None:
    ckw = {k: tuple(v) if isinstance(v, list) else v for k, v in con.items() if k in _CONTROLLER_KEYS}
    if dof == 6:
        base = MISSION_CLASSES[6]().controller
        ckw = {"Lambda": base.Lambda, "K_D": base.K_D, **ckw}
        made = _checked("controller", lambda: c6.Controller6Config(**ckw), problems)
    else:
        made = _checked("controller", lambda: ctl.ControllerConfig(**ckw), problems)
    if made is not None:
        kw["controller"] = made
    if "theta0" in con:
        kw["theta0"] = tuple(float(x) for x in con["theta0"])
    if "theta0_factor" in con:
        factor = float(con["theta0_factor"])
        if _checked("controller", lambda: MISSION_CLASSES[dof](theta0_factor=factor), problems) is not None:
            kw["theta0_factor"] = factor


def _guidance(gui: dict, dof: int, kw: dict, problems: list) -> None:
    if "waypoints" in gui:
        width = 3 if dof == 6 else 2
        bad = sorted({len(p) for p in gui["waypoints"]} - {width})
        if bad:
            what = "[x, y, z] (z the depth, down)" if dof == 6 else "[x, y] (dof = 6 for [x, y, z])"
            problems.append(f"[guidance] waypoints has rows of {bad[0]} numbers, expected {what}")
        else:
            kw["waypoints"] = tuple(tuple(float(x) for x in p) for p in gui["waypoints"])
    for k in ("u_c", "v_c", "rho0"):
        if k in gui:
            kw[k] = float(gui[k])
    if "theta_max_deg" in gui:
        kw["theta_max"] = gui["theta_max_deg"] * _DEG
    # the guidance's own checks, with every other key at its default (the problems are [guidance]'s)
    defaults = MISSION_CLASSES[dof]()
    gkw = {k: kw.get(k, getattr(defaults, k)) for k in ("waypoints", "u_c", "v_c", "rho0", "theta_max")
           if hasattr(defaults, k)}
    if _checked("guidance", lambda: replace(defaults, **gkw).guidance(), problems) is None:
        for k in gkw:
            kw.pop(k, None)


def _noise(noi: dict, dof: int, kw: dict, problems: list) -> None:
    nkw = {field_: noi[key] * scale for key, field_, scale in NOISE_KEYS if key in noi}
    if "seed" in noi:
        nkw["seed"] = noi["seed"]
    if "r_a" in noi:
        nkw["r_a"] = tuple(noi["r_a"])
    nkw["noise_enabled"] = bool(noi.get("enabled", False))
    planar = _checked("noise", lambda: sn.SensorConfig(**nkw), problems)
    if dof == 6:
        akw = {field_: noi[key] * scale for key, field_, scale in NOISE6_KEYS if key in noi}
        if "added" in noi:
            akw["enable_added"] = noi["added"]
        sensors = _checked("noise", lambda: s6.Sensor6Config(planar=planar or sn.NO_NOISE, **akw), problems)
        if planar is not None and sensors is not None:
            kw["sensors"] = sensors
    elif planar is not None:
        kw["sensors"] = planar


def _run_and_observer(run: dict, obs: dict, dof: int, kw: dict, problems: list) -> None:
    cls = MISSION_CLASSES[dof]
    if "method" in obs and _checked("observer", lambda: cls(observer=obs["method"]), problems) is not None:
        kw["observer"] = obs["method"]
    if "use" in obs:
        kw["use_observer"] = obs["use"]
    rkw = {k: float(run[k]) for k in ("duration", "step") if k in run}
    if _checked("run", lambda: cls(**rkw), problems) is not None:
        kw.update(rkw)


def parse_scenario(data: dict, base_dir: Path | None = None) -> Scenario:
    """Validate a scenario dict (parsed TOML); raise ConfigurationError listing every problem.

    Each section is checked by the configuration's own checks with the other sections at their
    defaults, so each problem is reported once, under its section; what only the whole shows (a theta0
    of the wrong length for the parameter set) is checked last."""
    problems: list[str] = []
    sec = _sections(data, problems)
    veh, con, gui, noi, obs, run = (sec[s] for s in ("vehicle", "controller", "guidance", "noise", "observer", "run"))
    dof = _dof(veh, sec, problems)
    kw: dict = {}
    _vehicle(veh, dof, kw, problems)
    _controller(con, dof, kw, problems)
    _guidance(gui, dof, kw, problems)
    _noise(noi, dof, kw, problems)
    _run_and_observer(run, obs, dof, kw, problems)
    mission = None
    if not problems:
        mission = _checked("", lambda: MISSION_CLASSES[dof](**kw), problems)
        if mission is not None:
            _checked("controller", mission.initial_theta, problems)
            if dof == 6 and "controller" in kw:
                _checked("controller", lambda: mission.controller.gamma(mission.n_theta), problems)
    elif "theta0" in kw:   # theta0 against the parameter set, whatever the rest gave
        theta_kw = {k: kw[k] for k in ("controller", "theta0", "theta0_factor", "parameter_set") if k in kw}
        cfg = _checked("controller", lambda: MISSION_CLASSES[dof](**theta_kw), [])
        if cfg is not None:
            _checked("controller", cfg.initial_theta, problems)
    algorithm = Algorithm.GAUSS_SEIDEL
    if "algorithm" in run:
        try:
            algorithm = Algorithm.parse(run["algorithm"])
        except ConfigurationError as exc:
            problems.extend(f"[run] {p}" for p in exc.problems)
    record = None
    if "record" in run:
        rec = [_split_var(r, "[run] record", problems) for r in run["record"]]
        record = tuple(r for r in rec if r is not None)
    bounds = {}
    for name, bound in run.get("bounds", {}).items():
        iv = _split_var(name, "[run.bounds]", problems)
        if iv is not None:
            if not bound > 0:
                problems.append(f"[run.bounds] {name} = {bound!r} must be > 0")
            bounds[iv] = float(bound)
    components = _components(sec["components"], LAYOUTS[dof].fmus, base_dir, problems)
    links = parse_links(sec["link"], problems)
    if problems:
        raise ConfigurationError(problems, "scenario")
    return Scenario(mission=mission, name=data.get("name", "scenario"), description=data.get("description", ""),
                    algorithm=algorithm, record=record, bounds=bounds, components=components, links=links)


def _components(tables: dict, instances: tuple, base_dir, problems: list) -> dict:
    components = {}
    for name, table in tables.items():
        if name not in instances:
            problems.append(f"[components.{name}]: the AUV system has no component {name!r} (it has "
                            f"{list(instances)}; [vehicle] dof selects the 3- or the 6-DOF system)")
            continue
        if not isinstance(table, dict):
            problems.append(f"[components] {name} must be a table with 'fmu' (and optional 'parameters')")
            continue
        extra = sorted(set(table) - {"fmu", "parameters"})
        if extra:
            problems.append(f"[components.{name}] unknown keys {extra} (known: fmu, parameters)")
        fmu = table.get("fmu")
        if not isinstance(fmu, str):
            problems.append(f"[components.{name}] fmu = {fmu!r} must be the path of an .fmu file")
            continue
        path = Path(fmu)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        if path.is_dir():
            problems.append(f"[components.{name}] fmu = {str(path)!r} is a directory, not an .fmu file")
        elif not path.is_file():
            problems.append(f"[components.{name}] FMU file {str(path)!r} does not exist")
        params = table.get("parameters")
        if params is not None and not isinstance(params, dict):
            problems.append(f"[components.{name}] parameters must be a table")
            params = None
        components[name] = (str(path), params)
    return components


# --------------------------------------------------------------------------------------------
# Link effects: [link.NAME] tables (the core's LinkEffect on the connections between two blocks)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class LinkSpec:
    """One ``[link.NAME]`` table: the connections from ``source`` to ``destination`` (each ``(block,)`` or
    ``(block, variable)``) carry ``effect``."""

    name: str
    source: tuple
    destination: tuple
    effect: LinkEffect


def _link_end(text: str, where: str, problems: list) -> tuple | None:
    """``(block,)`` or ``(block, variable)``; the block is checked against the system in :func:`apply_links`."""
    block, dot, var = text.partition(".")
    if not block or (dot and not var):
        problems.append(f"{where} = {text!r} is not a block name nor 'block.variable'")
        return None
    return (block, var) if var else (block,)


def parse_links(tables: dict, problems: list) -> tuple:
    """The :class:`LinkSpec` of every ``[link.NAME]`` table with an effect (a link whose effects are all
    zero is the plain connection, so it is left out: the run is today's bit for bit). Problems (unknown
    keys, wrong types, values out of range, malformed ends) are appended to ``problems``; whether the
    blocks exist and are connected is checked on the system (:func:`apply_links`)."""
    keys = SCHEMA["link"]
    out = []
    for name, table in tables.items():
        where = f"[link.{name}]"
        if not isinstance(table, dict):
            problems.append(f"{where} must be a table with from, to and the effects ({', '.join(sorted(keys))})")
            continue
        bad = False
        for key, value in table.items():
            spec = keys.get(key)
            if spec is None:
                problems.append(f"{where} unknown key {key!r} (known: {', '.join(sorted(keys))})")
                bad = True
            elif not _type_ok(value, spec):
                want = " or ".join(t.__name__ for t in spec) if spec != _NUM else "a number"
                problems.append(f"{where} {key} = {value!r} must be {'an integer' if spec == (int,) else want}")
                bad = True
        ends = []
        for key in ("from", "to"):
            if key not in table:
                problems.append(f"{where} needs {key!r} (a block, or 'block.variable')")
            elif isinstance(table[key], str):
                ends.append(_link_end(table[key], f"{where} {key}", problems))
        if bad or len(ends) != 2 or None in ends:
            continue
        try:
            effect = LinkEffect(**{k: table[k] for k in keys if k in table and k not in ("from", "to")})
        except ConfigurationError as exc:
            problems.extend(f"{where} {p}" for p in exc.problems)
            continue
        if not effect.is_null:
            out.append(LinkSpec(name, ends[0], ends[1], effect))
    return tuple(out)


def apply_links(system: System, links) -> System:
    """``system`` with the effect of every link on its connections; a link between blocks that are not
    connected (in that direction) is a ConfigurationError naming the table."""
    problems = []
    blocks = [c.name for c in system.components]
    for spec in links:
        unknown = [end[0] for end in (spec.source, spec.destination) if end[0] not in blocks]
        if unknown:
            problems.append(f"[link.{spec.name}] {', '.join(repr(b) for b in unknown)} is not a block of the system "
                            f"(it has {', '.join(blocks)})")
            continue
        try:
            system = system.with_link(spec.source, spec.destination, spec.effect)
        except ConfigurationError as exc:
            problems.extend(f"[link.{spec.name}] {p}" for p in exc.problems)
    if problems:
        raise ConfigurationError(problems, "scenario")
    return system


def load_scenario(path, data: dict | None = None) -> Scenario:
    """Read and validate a TOML scenario file (``data``: its contents, if already read with ``read_toml``)."""
    path = Path(path)
    if data is None:
        data = read_toml(path, "scenario")
    sc = parse_scenario(data, base_dir=path.parent)
    return sc if "name" in data else replace(sc, name=path.stem)
