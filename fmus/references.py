"""Reference results of the five FMUs in FMI cross-check form, computed from the pure ``models/`` functions.

Files, per FMU folder ``fmus/<name>/`` whose modelIdentifier is ``<Model>`` (AuvPlant, AuvSensors, ...):

  ``<Model>_in.csv``             ``"time"`` + every input, one row per communication point (0.5 s grid)
  ``<Model>_ref.csv``            ``"time"`` + every output at every communication point, default parameters
  ``<Model>_<variant>_ref.csv``  the same inputs with the start values of a variant (:data:`REFERENCE_SETS`)
  ``<Model>_ref.opt``            ``StartTime``, ``StopTime``, ``StepSize``, ``RelTol``

Names are quoted (``"time","tau_X",...``), floats are written with ``repr`` (they round-trip exactly),
Integer and Boolean outputs as integers (``finished``: 0/1). ``fmpy.util.read_csv`` reads all of them.

What is emulated (fmpy 0.3.x ``simulation.simulateCS``, the way ``fmpy.simulate_fmu`` drives a
co-simulation FMU with ``input=<_in.csv>`` and ``output_interval=StepSize``):

  t_0 = StartTime, t_k = StartTime + k * StepSize
  setupExperiment(t_0); start values; enterInitializationMode; inputs u(t_0); exitInitializationMode
  record y(t_0)
  for k = 0 .. N-1:  inputs u(t_k); doStep(t_k, t_{k+1} - t_k); record y(t_{k+1})

fmpy interpolates continuous inputs linearly; at a grid point that is the row itself, exactly (so the
files keep every input on the 0.5 s grid and never repeat a time, which fmpy would take for an input
event). Each block samples its inputs at the end of initialisation and at the end of each doStep, so
when an FMU runs *alone* under fmpy its output at t_{k+1} sees the input row of t_k (fmpy sets inputs
before a step). In a Gauss-Seidel co-simulation the upstream FMU has already stepped to t_{k+1} and the
same block sees the value at t_{k+1}; the files describe the standalone case.

The emulators below call the same ``models`` functions, with the same arguments, as the slaves do, so
an FMU stepped by fmpy reproduces its reference bit for bit (tests/fmus/test_all_fmus.py). Default
parameter values come from each FMU's declaration (``INTERFACE`` of its ``slave.py``); the Integer
selectors (``parameter_set``, ``integration_method``, ``law``, ``modification``) are decoded through the
code tables of ``models`` that the slaves use (``PARAMETER_SET_NAMES``, ``METHOD_CODES``, ``LAW_CODES``,
``MODIFICATION_CODES``): a change of a table shows up against the committed ``_ref.csv`` files.

Command line (rewrites the files beside this module, i.e. in the source tree of an editable install)::

    python -m auvcosim.fmus.references            # write all reference files and README tables
    python -m auvcosim.fmus.references --readme   # only rewrite the README interface/reference blocks
    python -m auvcosim.fmus.references --check    # list stale files, exit status 1 if any

``--check`` compares the committed tables with a fresh generation within :data:`.tolerance.REFERENCE_RTOL`
of each column's largest magnitude (the files may come from a CPU that rounds a last bit differently),
the ``.opt`` files and README blocks byte for byte, and prints how many files were bit-identical and
the worst deviation it saw.
"""
from __future__ import annotations

import argparse
import functools
import importlib.util
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from auvcosim.models import controllers as ctl
from auvcosim.models import guidance as gd
from auvcosim.models import observers as ob
from auvcosim.models import sensors as sn
from auvcosim.models.integration import METHOD_CODES, IntegratorConfig, integrate_step
from auvcosim.models.kinematics import wrap_angle
from auvcosim.models.params import PARAMETER_SET_NAMES, parameter_set
from auvcosim.models.plant import nu_dot, vehicle_rhs

from .blocks import sensing
from .interface import Causality, Var, VarType, interface_table
from .tolerance import REFERENCE_RTOL, Deviation, deviation

__all__ = ["FMUS_ROOT", "FMU_FOLDERS", "MODEL_IDENTIFIERS", "ReferenceExperiment", "EXPERIMENTS",
           "ReferenceSet", "REFERENCE_SETS", "Table", "load_interface", "parameter_defaults",
           "reference_inputs", "reference_outputs", "opt_text", "write_references", "check_references",
           "FileCheck", "compare_file", "compare_files", "check_summary", "Registry", "REGISTRY", "registry_inputs",
           "registry_outputs", "registry_files", "write_registry", "check_registry", "run_command", "expected_files",
           "readme_text", "update_readmes", "readme_problems", "main"]

FMUS_ROOT = Path(__file__).resolve().parent
FMU_FOLDERS = ("plant", "sensors", "observer", "guidance", "controller")
MODEL_IDENTIFIERS = {"plant": "AuvPlant", "sensors": "AuvSensors", "observer": "AuvObserver",
                     "guidance": "AuvGuidance", "controller": "AuvController"}

# -- experiments and sets ---------------------------------------------------------------------------

@dataclass(frozen=True)
class ReferenceExperiment:
    """The ``_ref.opt`` of one FMU. ``rel_tol`` goes to fmi2SetupExperiment; the five FMUs ignore it
    (the plant has its own ``rtol`` parameter), it is there because the cross-check format requires it."""

    start_time: float
    stop_time: float
    step_size: float = 0.5
    rel_tol: float = 1e-6

    @property
    def n_steps(self) -> int:
        return int(round((self.stop_time - self.start_time) / self.step_size))

    def times(self) -> np.ndarray:
        """Communication points as fmpy computes them: t_0 = start, t_k = start + k * step."""
        t = [self.start_time] + [self.start_time + k * self.step_size for k in range(1, self.n_steps + 1)]
        return np.array(t, dtype=float)


EXPERIMENTS = {
    "plant": ReferenceExperiment(0.0, 60.0),
    "sensors": ReferenceExperiment(0.0, 60.0),
    "observer": ReferenceExperiment(0.0, 120.0),
    "guidance": ReferenceExperiment(0.0, 120.0),
    "controller": ReferenceExperiment(0.0, 120.0),
}


@dataclass(frozen=True)
class ReferenceSet:
    """One reference result: an FMU folder, a variant name ('' = default parameters) and its start values."""

    folder: str
    variant: str = ""
    start_values: tuple[tuple[str, object], ...] = ()
    description: str = "default parameters"

    @property
    def model(self) -> str:
        return MODEL_IDENTIFIERS[self.folder]

    @property
    def name(self) -> str:
        return self.model + (f"_{self.variant}" if self.variant else "")

    @property
    def in_file(self) -> str:
        return f"{self.model}_in.csv"

    @property
    def ref_file(self) -> str:
        return f"{self.name}_ref.csv"

    @property
    def opt_file(self) -> str:
        return f"{self.model}_ref.opt"

    @property
    def experiment(self) -> ReferenceExperiment:
        return EXPERIMENTS[self.folder]

    def start(self) -> dict:
        """Start values as a dict (for ``fmpy.simulate_fmu(start_values=...)``)."""
        return dict(self.start_values)


REFERENCE_SETS = (
    ReferenceSet("plant"),
    ReferenceSet("plant", "healey_lienard", (("parameter_set", 1), ("psi0", 0.5), ("u0", 1.0)),
                 "Healey & Lienard parameters, initial heading 0.5 rad and surge speed 1 m/s"),
    ReferenceSet("plant", "dop853", (("integration_method", 2),), "scipy DOP853 (rtol 1e-9, atol 1e-12)"),
    ReferenceSet("sensors"),
    ReferenceSet("sensors", "position_noise", (("bound_x", 1.0), ("bound_y", 1.0), ("enable_u", False),
                                               ("seed", 7)),
                 "+-1 m position noise, no surge noise, seed 7"),
    ReferenceSet("sensors", "noise_off", (("noise_enabled", False),), "noise switched off"),
    ReferenceSet("observer"),
    ReferenceSet("observer", "kalman", (("method", 1),), "Kalman-filter observer (12)-(17)"),
    ReferenceSet("observer", "acc_filter", (("method", 2),), "nonlinear observer with filter (25)"),
    ReferenceSet("guidance"),
    ReferenceSet("guidance", "fast", (("rho0", 5.0), ("w_n", 0.3), ("T", 3.0), ("T_f", 3.0), ("u_c", 2.0)),
                 "rho0 5 m, w_n 0.3 rad/s, T = T_f = 3 s, u_c 2 m/s"),
    ReferenceSet("controller"),
    ReferenceSet("controller", "dcal", (("law", 1),), "DCAL (47)/(49)"),
    ReferenceSet("controller", "dcal_fixed", (("law", 1), ("adaptive", False)), "DCAL, fixed theta^ = theta0"),
    ReferenceSet("controller", "pd", (("law", 2),), "PD baseline tau = -K_D s"),
    ReferenceSet("controller", "asb_sigma", (("modification", 1), ("mod_gain", 0.05)),
                 "ASB with the sigma-modification, gain 0.05"),
)


# -- the declarations ---------------------------------------------------------------------------------

def load_interface(folder: str, root: Path | None = None) -> tuple[Var, ...]:
    """``INTERFACE`` of ``<root>/<folder>/slave.py`` (imported under a private module name)."""
    return _load_interface((FMUS_ROOT if root is None else Path(root)).resolve() / folder / "slave.py", folder)


@functools.lru_cache(maxsize=None)
def _load_interface(path: Path, folder: str) -> tuple[Var, ...]:
    spec = importlib.util.spec_from_file_location(f"_auvcosim_reference_slave_{folder}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.INTERFACE


def parameter_defaults(folder: str, root: Path | None = None) -> dict:
    """{name: start} of every parameter of the FMU, as declared."""
    return {v.name: v.start for v in load_interface(folder, root) if v.causality == Causality.parameter}


def _names(variables: Sequence[Var], causality: Causality) -> tuple[str, ...]:
    return tuple(v.name for v in variables if v.causality == causality)


def _vec(p: Mapping, name: str, n: int) -> tuple[float, ...]:
    return tuple(float(p[f"{name}[{i}]"]) for i in range(1, n + 1))


# -- tables -------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Table:
    """Columns ``names`` (the first is "time") over rows ``values`` (float ndarray, shape (rows, cols));
    ``integer`` names the columns written as integers."""

    names: tuple[str, ...]
    values: np.ndarray
    integer: frozenset = frozenset()

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.names.index(name)]

    def to_csv(self) -> str:
        lines = [",".join(f'"{n}"' for n in self.names)]
        ints = [n in self.integer for n in self.names]
        for row in self.values:
            lines.append(",".join(str(int(v)) if is_int else repr(float(v)) for v, is_int in zip(row, ints)))
        return "\n".join(lines) + "\n"

    @classmethod
    def from_csv(cls, text: str) -> "Table":
        lines = text.splitlines()
        names = tuple(n.strip().strip('"') for n in lines[0].split(","))
        values = np.array([[float(x) for x in line.split(",")] for line in lines[1:] if line.strip()])
        return cls(names, values.reshape(-1, len(names)))


def _plus_zero(values) -> np.ndarray:
    """Float array with -0.0 replaced by +0.0 (a signed zero would survive the CSV but confuse atan2)."""
    return np.asarray(values, dtype=float) + 0.0


# -- inputs ---------------------------------------------------------------------------------------------

def piecewise_constant(t: float, levels: Sequence[tuple[float, float]]) -> float:
    """Piecewise-constant signal: the level of the last (t_start, level) with t_start <= t (0 before)."""
    value = 0.0
    for t_start, level in levels:
        if t >= t_start:
            value = level
    return value


_TAU_STEPS = {  # plant input: force and moment steps [N, N, N m] at grid points
    "tau_X": ((2.0, 400.0), (40.0, 100.0)),
    "tau_Y": ((10.0, 200.0), (30.0, 0.0)),
    "tau_N": ((5.0, 300.0), (15.0, 0.0), (20.0, -300.0), (30.0, 0.0), (45.0, 150.0)),
}


def _smooth_tau(t: float) -> np.ndarray:
    """A smooth force/moment history [N, N, N m] that drives the truth trajectory."""
    return np.array([300.0 + 150.0 * math.sin(0.1 * t), 150.0 * math.sin(0.07 * t), 200.0 * math.sin(0.05 * t)])


def smooth_truth(times: np.ndarray) -> np.ndarray:
    """Truth [x, y, psi, u, v, r, u', v', r'] (TRUTH_NAMES) at ``times``: the paper's plant (App. B) from rest
    under :func:`_smooth_tau`, integrated by RK4 with 0.01 s steps and the force varying inside the steps.
    (Computed once per grid.)"""
    return _smooth_truth(tuple(float(t) for t in times)).copy()


@functools.lru_cache(maxsize=4)
def _smooth_truth(times: tuple) -> np.ndarray:
    p = parameter_set("paper")
    cfg = IntegratorConfig(max_step=0.01)

    def rhs(t, x, _u, par):
        return vehicle_rhs(t, x, _smooth_tau(t), par)

    x = np.zeros(6)
    rows = []
    for k, t in enumerate(times):
        rows.append(np.concatenate((x, nu_dot(x[3:], _smooth_tau(t), p))))
        if k + 1 < len(times):
            x = integrate_step(rhs, t, x, times[k + 1] - t, None, p, cfg)
    return np.array(rows)


def waypoint_track(times: np.ndarray, waypoints: Sequence[tuple[float, float]], speed: float = 5.0,
                   bump: float = 3.0) -> np.ndarray:
    """Position track [x, y] (m) along the legs between ``waypoints`` at ``speed`` (m/s), displaced
    sideways by ``bump * sin(pi s / L)`` on each leg (s along the leg of length L, so the track passes
    through every way-point); it stops at the last way-point."""
    wps = np.asarray(waypoints, dtype=float)
    legs = np.diff(wps, axis=0)
    lengths = np.hypot(legs[:, 0], legs[:, 1])
    ends = np.cumsum(lengths)
    out = []
    for t in times:
        dist = speed * float(t)
        if dist >= ends[-1]:
            out.append(wps[-1])
            continue
        i = int(np.searchsorted(ends, dist, side="right"))
        s = dist - (ends[i - 1] if i > 0 else 0.0)
        direction = legs[i] / lengths[i]
        normal = np.array([-direction[1], direction[0]])
        out.append(wps[i] + s * direction + bump * math.sin(math.pi * s / lengths[i]) * normal)
    return np.array(out)


def _plant_inputs(times):
    return {name: [piecewise_constant(t, levels) for t in times] for name, levels in _TAU_STEPS.items()}


def _sensor_inputs(times):
    truth = smooth_truth(times)
    return {name: truth[:, i] for i, name in enumerate(sn.TRUTH_NAMES)}


_OBSERVER_NOISE = sn.SensorConfig.observer_study(seed=1)  # +-1 m position noise (sec. 3.4), nothing else


def _observer_inputs(times):
    """Measurements of the smooth truth by the sensor block with the observer study's +-1 m position noise."""
    truth = smooth_truth(times)
    state = sn.sensor_initial_state(_OBSERVER_NOISE)
    rows = []
    for t, tr in zip(times, truth):
        state, meas = sn.sensor_step(state, tr, t, _OBSERVER_NOISE)
        rows.append(meas)
    meas = np.array(rows)
    names = ("x_m", "y_m", "psi_m", "r_m", "ax_m", "ay_m", "az_m")
    return {n: meas[:, sn.MEASUREMENT_NAMES.index(n)] for n in names}


def _guidance_waypoints(p: Mapping) -> tuple[tuple[float, float], ...]:
    n = int(p["n_waypoints"])
    return tuple((float(p[f"wp_x[{i}]"]), float(p[f"wp_y[{i}]"])) for i in range(1, n + 1))


def _guidance_inputs(times):
    track = waypoint_track(times, _guidance_waypoints(parameter_defaults("guidance")))
    return {"x_m": track[:, 0], "y_m": track[:, 1]}


def _controller_inputs(times):
    """Desired states: the guidance model on the way-point track (desired at t_k from the position at t_k);
    measured: desired plus known tracking errors, the heading wrapped to [-pi, pi] (psi_d is unwrapped)."""
    p = parameter_defaults("guidance")
    params = _guidance_params(p)
    track = waypoint_track(times, _guidance_waypoints(p))
    z = gd.initial_guidance_state(params, p["psi0"], p["u0"], p["v0"], track[0, 0], track[0, 1])
    desired = []
    for k, t in enumerate(times):
        h = times[k + 1] - t if k + 1 < len(times) else times[1] - times[0]
        z, out = gd.guidance_step(z, track[k, 0], track[k, 1], h, params)
        desired.append(out[:7])
    des = np.array(desired, dtype=float)
    cols = {n: des[:, i] for i, n in enumerate(ctl.DESIRED_NAMES)}
    t = np.asarray(times)
    cols["psi_m"] = np.array([wrap_angle(a) for a in cols["psi_d"] + 0.05 * np.sin(0.2 * t)])
    cols["u_m"] = cols["u_d"] - 0.2 * np.exp(-t / 30.0) + 0.02 * np.sin(0.3 * t)
    cols["v_m"] = cols["v_d"] + 0.05 * np.sin(0.1 * t)
    cols["r_m"] = cols["r_d"] + 0.01 * np.cos(0.2 * t)
    return cols


_INPUT_GENERATORS: dict[str, Callable] = {
    "plant": _plant_inputs, "sensors": _sensor_inputs, "observer": _observer_inputs,
    "guidance": _guidance_inputs, "controller": _controller_inputs,
}


# -- the emulated FMUs ------------------------------------------------------------------------------------
# Each emulator gets the parameters p, the times t_0..t_N and the input rows u[k] (dict name -> value at
# t_k) and returns one dict of outputs per communication point, in the order fmpy records them.

def _plant(p, times, rows):
    vehicle = parameter_set(PARAMETER_SET_NAMES[p["parameter_set"]])
    cfg = IntegratorConfig(method=METHOD_CODES[p["integration_method"]], max_step=p["max_step"], rtol=p["rtol"],
                           atol=p["atol"])

    def out(x, acc):
        return dict(zip(("x", "y", "psi", "u", "v", "r", "u_dot", "v_dot", "r_dot"), [*x, *acc]))

    x = np.array([p["x0"], p["y0"], p["psi0"], p["u0"], p["v0"], p["r0"]])
    acc = nu_dot(x[3:], np.zeros(3), vehicle)                 # at initialisation nu' with tau = 0
    result = [out(x, acc)]
    for k in range(len(times) - 1):
        tau = np.array([rows[k]["tau_X"], rows[k]["tau_Y"], rows[k]["tau_N"]])  # held over [t_k, t_k+1]
        x = integrate_step(vehicle_rhs, times[k], x, times[k + 1] - times[k], tau, vehicle, cfg)
        acc = nu_dot(x[3:], tau, vehicle)
        result.append(out(x, acc))
    return result


def sampled_block(cfg, times, rows, initial_state, step, inputs, outputs) -> list[dict]:
    """The outputs of a sample-and-hold block (the 3- or 6-DOF sensors) run alone: ``state =
    initial_state(cfg)``, sampled by ``step(state, u, t, cfg) -> (state, y)`` at t_0 with the first input row,
    then at each step's end with the row of the step's start; ``u`` is the row's ``inputs``, ``y`` named
    ``outputs``."""
    def values(row):
        return np.array([row[n] for n in inputs])

    state = initial_state(cfg)
    state, y = step(state, values(rows[0]), times[0], cfg)   # sample at t_0
    result = [dict(zip(outputs, y))]
    for k in range(len(times) - 1):
        h = times[k + 1] - times[k]
        state, y = step(state, values(rows[k]), times[k] + h, cfg)  # sample at the step's end
        result.append(dict(zip(outputs, y)))
    return result


def _sensors(p, times, rows):
    return sampled_block(sensing.sensor_config(p.__getitem__), times, rows, sn.sensor_initial_state, sn.sensor_step,
                         sn.TRUTH_NAMES, sn.MEASUREMENT_NAMES)


_OBSERVER_INPUTS = ("x_m", "y_m", "psi_m", "r_m", "ax_m", "ay_m", "az_m")


def _observer(p, times, rows):
    method = p["method"]
    gains = ob.ObserverGains(K10=_vec(p, "K10", 3), K20=_vec(p, "K20", 3), T=p["T"], K00=_vec(p, "K00", 3))
    kalman = ob.KalmanConfig(Q=_vec(p, "Q", 6), R=_vec(p, "R", 3), P0=_vec(p, "P0", 6))
    v0, x0 = (p["u_hat0"], p["v_hat0"], 0.0), (p["x_hat0"], p["y_hat0"], 0.0)
    if method == 1:
        xi = ob.kalman_initial_state(v0, x0, kalman)
    elif method == 2:
        xi = ob.acc_observer_initial_state(v0, x0)
    else:
        xi = ob.observer_initial_state(v0, x0)

    def out(xi):
        return {"u_hat": xi[0], "v_hat": xi[1], "x_hat": xi[3], "y_hat": xi[4]}

    held = np.array([rows[0][n] for n in _OBSERVER_INPUTS])   # sampled at initialisation
    result = [out(xi)]
    for k in range(len(times) - 1):
        h = times[k + 1] - times[k]
        x_m, y_m, psi, r, ax, ay, az = (float(v) for v in held)
        q, omega, pos = (0.0, 0.0, psi), (0.0, 0.0, r), (x_m, y_m, 0.0)
        if method == 2:
            xi = ob.acc_observer_step(xi, pos, q, omega, h, gains)
        else:
            a_c = ob.acceleration_correction(q, omega, (0.0, 0.0, 0.0), (p["r_a_x"], p["r_a_y"], p["r_a_z"]),
                                             p["g"])
            args = (xi, pos, q, omega, (ax, ay, az), a_c, h)
            xi = ob.kalman_step(*args, kalman) if method == 1 else ob.observer_step(*args, gains)
        held = np.array([rows[k][n] for n in _OBSERVER_INPUTS])  # sampled at the end of the step
        result.append(out(xi))
    return result


def _guidance_params(p) -> gd.GuidanceParameters:
    return gd.GuidanceParameters(waypoints=_guidance_waypoints(p), u_c=p["u_c"], v_c=p["v_c"], rho0=p["rho0"],
                                 zeta=p["zeta"], w_n=p["w_n"], T=p["T"], T_f=p["T_f"])


def _guidance(p, times, rows):
    params = _guidance_params(p)

    def sample(z, row):
        z, o = gd.guidance_sample(z, row["x_m"], row["y_m"], params)
        values = dict(zip(("psi_d", "r_d", "rdot_d", "u_d", "udot_d", "v_d", "vdot_d"), o[:7]))
        values.update(wp_index=int(o.wp_index), finished=bool(o.finished), psi_c=float(o.psi_c))
        return z, values

    z = gd.initial_guidance_state(params, p["psi0"], p["u0"], p["v0"], rows[0]["x_m"], rows[0]["y_m"])
    z, values = sample(z, rows[0])
    result = [values]
    for k in range(len(times) - 1):
        z = gd.guidance_propagate(z, times[k + 1] - times[k], params)   # filters to t_k+1 (exact ZOH)
        z, values = sample(z, rows[k])                                   # position sampled at the step's end
        result.append(values)
    return result


_CONTROLLER_INPUTS = ctl.DESIRED_NAMES + ("psi_m", "u_m", "v_m", "r_m")


def _controller(p, times, rows):
    kw = {}
    if not p["dcal_paper_gains"]:
        kw.update(K_p=_vec(p, "K_p", 3), K_d=_vec(p, "K_d", 3))
    mod = ctl.MODIFICATION_CODES[p["modification"]]
    tbar = None
    if mod is not ctl.Modification.NONE:
        tbar = _vec(p, "theta0", 8) if p["theta_bar_is_theta0"] else _vec(p, "theta_bar", 8)
    cfg = ctl.ControllerConfig(law=ctl.LAW_CODES[p["law"]], adaptive=bool(p["adaptive"]), Lambda=_vec(p, "Lambda", 3),
                               K_D=_vec(p, "K_D", 3), K_f=_vec(p, "K_f", 3), Gamma=_vec(p, "Gamma", 8),
                               modification=mod, mod_gain=p["mod_gain"], theta_bar=tbar, **kw)

    def sample(theta, row):
        held = np.array([row[n] for n in _CONTROLLER_INPUTS])
        _, tau, s = ctl.controller_step(theta, held[:7], held[7:], 1.0, cfg)  # tau, s with the current theta^
        values = dict(zip(("tau_X", "tau_Y", "tau_N"), tau))
        values.update({f"theta_hat[{i + 1}]": th for i, th in enumerate(theta)})
        values.update({f"s[{i + 1}]": si for i, si in enumerate(s)})
        return held, values

    theta = ctl.initial_state(_vec(p, "theta0", 8))
    held, values = sample(theta, rows[0])
    result = [values]
    for k in range(len(times) - 1):
        h = times[k + 1] - times[k]
        theta, _, _ = ctl.controller_step(theta, held[:7], held[7:], h, cfg)   # Euler update of (48)/(49)
        held, values = sample(theta, rows[k])
        result.append(values)
    return result


_EMULATORS: dict[str, Callable] = {
    "plant": _plant, "sensors": _sensors, "observer": _observer, "guidance": _guidance, "controller": _controller,
}


def opt_text(experiment: ReferenceExperiment) -> str:
    """Content of a ``_ref.opt`` file (FMI cross-check rules)."""
    return (f"StartTime, {experiment.start_time!r}\nStopTime, {experiment.stop_time!r}\n"
            f"StepSize, {experiment.step_size!r}\nRelTol, {experiment.rel_tol!r}\n")


# -- one driver for every registry of FMUs with references --------------------------------------------------

@dataclass(frozen=True)
class Registry:
    """A family of FMUs with cross-check references: its sets (each folder's default first), how a folder's
    inputs are made (``inputs[folder](times) -> {input name: column}``) and its emulator
    (``emulators[folder](p, times, rows)``: one dict of outputs per communication point). The five 3-DOF FMUs
    are :data:`REGISTRY`, the five 6-DOF ones ``references6.REGISTRY6``; one set of functions serves both."""

    command: str                                   # the module that rewrites the files (python -m ...)
    sets: tuple
    inputs: Mapping[str, Callable]
    emulators: Mapping[str, Callable]
    readmes: bool = False                          # its READMEs carry the generated reference blocks

    @property
    def folders(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(r.folder for r in self.sets))

    def experiment(self, folder: str) -> ReferenceExperiment:
        return next(r.experiment for r in self.sets if r.folder == folder)


def registry_inputs(registry: Registry, folder: str, root: Path | None = None) -> Table:
    """The ``_in.csv`` table of an FMU: time and every input, in declaration order."""
    times = registry.experiment(folder).times()
    cols = registry.inputs[folder](times)
    names = _names(load_interface(folder, root), Causality.input)
    values = np.column_stack([times] + [_plus_zero(cols[n]) for n in names])
    return Table(("time",) + names, values)


def registry_outputs(registry: Registry, ref: ReferenceSet, inputs: Table | None = None,
                     root: Path | None = None) -> Table:
    """The ``_ref.csv`` table of ``ref``: time and every output (declaration order) at every communication
    point, as fmpy.simulate_fmu would record it with ``inputs`` (default: :func:`registry_inputs`)."""
    variables = load_interface(ref.folder, root)
    inputs = registry_inputs(registry, ref.folder, root) if inputs is None else inputs
    p = {v.name: v.start for v in variables if v.causality == Causality.parameter}
    unknown = sorted(set(ref.start()) - set(p))
    if unknown:
        raise ValueError(f"reference set {ref.name}: {unknown} are not parameters of {ref.model}")
    p.update(ref.start())
    times = inputs.column("time")
    rows = [dict(zip(inputs.names, row)) for row in inputs.values]
    result = registry.emulators[ref.folder](p, times, rows)
    outputs = [v for v in variables if v.causality == Causality.output]
    values = np.array([[times[k]] + [float(r[v.name]) for v in outputs] for k, r in enumerate(result)])
    integer = frozenset(v.name for v in outputs if v.type in (VarType.Integer, VarType.Boolean))
    return Table(("time",) + tuple(v.name for v in outputs), values, integer)


def registry_files(registry: Registry, root: Path | None = None,
                   folders: Sequence[str] | None = None) -> dict[Path, str]:
    """{path: fresh text} of every ``_in.csv``, ``_ref.opt`` and ``_ref.csv`` of ``folders`` (default all)."""
    root = FMUS_ROOT if root is None else Path(root)
    folders = registry.folders if folders is None else folders
    files: dict[Path, str] = {}
    inputs = {}
    for ref in (r for r in registry.sets if r.folder in folders):
        folder = root / ref.folder
        if ref.folder not in inputs:
            inputs[ref.folder] = registry_inputs(registry, ref.folder, root)
            files[folder / ref.in_file] = inputs[ref.folder].to_csv()
            files[folder / ref.opt_file] = opt_text(ref.experiment)
        files[folder / ref.ref_file] = registry_outputs(registry, ref, inputs[ref.folder], root).to_csv()
    return files


def write_registry(registry: Registry, root: Path | None = None) -> list[Path]:
    """(Re)write every ``_in.csv``, ``_ref.csv`` and ``_ref.opt``; return the files whose content changed."""
    changed = []
    for path, text in registry_files(registry, root).items():
        if not path.is_file() or path.read_text(encoding="utf-8") != text:
            path.write_text(text, encoding="utf-8")
            changed.append(path)
    return changed


@dataclass(frozen=True)
class FileCheck:
    """One reference file against a fresh generation: ``problem`` ('' if current) and, for a CSV that
    could be compared number by number, its :class:`.tolerance.Deviation`."""

    path: Path
    problem: str = ""
    deviation: Deviation | None = None

    @property
    def bit_identical(self) -> bool:
        return not self.problem and (self.deviation is None or self.deviation.bit_identical)


def compare_file(path: Path, fresh: str, rtol: float = REFERENCE_RTOL) -> FileCheck:
    """A committed file against its fresh text: a CSV table within ``rtol`` of each column's scale
    (same column names, same number of rows), any other file byte for byte."""
    if not path.is_file():
        return FileCheck(path, "missing")
    text = path.read_text(encoding="utf-8")
    if text == fresh:
        return FileCheck(path, "", Deviation(0.0, bit_identical=True) if path.suffix == ".csv" else None)
    if path.suffix != ".csv":
        return FileCheck(path, "differs from a fresh generation")
    try:
        old, new = Table.from_csv(text), Table.from_csv(fresh)
    except ValueError as exc:
        return FileCheck(path, f"not a table ({exc})")
    if old.names != new.names:
        return FileCheck(path, f"columns {old.names} differ from a fresh generation's {new.names}")
    dev = deviation(new.values, old.values)
    if dev.shape_mismatch:
        return FileCheck(path, f"{old.values.shape[0]} rows, a fresh generation has {new.values.shape[0]}", dev)
    if not dev.within(rtol):
        return FileCheck(path, f"deviation {dev.describe(old.names, old.values[:, 0])} > {rtol:g}", dev)
    return FileCheck(path, "", dev)


def compare_files(files: Mapping[Path, str], rtol: float = REFERENCE_RTOL) -> list[FileCheck]:
    return [compare_file(path, text, rtol) for path, text in files.items()]


def check_registry(registry: Registry, root: Path | None = None, folders: Sequence[str] | None = None) -> list[str]:
    """Problems (missing or stale reference files of ``folders``) against a fresh generation, the CSV
    tables within :data:`.tolerance.REFERENCE_RTOL` of each column's scale; [] if current."""
    return [f"{c.path}: {c.problem} (run python -m {registry.command})"
            for c in compare_files(registry_files(registry, root, folders)) if c.problem]


def check_summary(checks: Sequence[FileCheck], rtol: float = REFERENCE_RTOL) -> str:
    """One line: how many files are bit-identical, how many within ``rtol``, and the worst deviation."""
    compared = [c for c in checks if c.deviation is not None and not c.deviation.shape_mismatch]
    same = sum(c.bit_identical for c in checks)
    line = f"{len(checks)} files: {same} bit-identical, {len(checks) - same - sum(bool(c.problem) for c in checks)} " \
           f"within {rtol:g} of the column scale, {sum(bool(c.problem) for c in checks)} stale"
    if compared:
        worst = max(compared, key=lambda c: c.deviation.worst)
        if worst.deviation.worst > 0.0:
            table = Table.from_csv(worst.path.read_text(encoding="utf-8"))
            line += f"; worst deviation {worst.deviation.describe(table.names, table.values[:, 0])} in {worst.path.name}"
    return line


# -- README blocks ----------------------------------------------------------------------------------------

INTERFACE_BEGIN, INTERFACE_END = "<!-- interface:begin -->", "<!-- interface:end -->"
REFERENCES_BEGIN, REFERENCES_END = "<!-- references:begin -->", "<!-- references:end -->"


def _references_block(folder: str) -> str:
    exp = EXPERIMENTS[folder]
    model = MODEL_IDENTIFIERS[folder]
    lines = [f"Inputs `{model}_in.csv`, options `{model}_ref.opt` (StartTime {exp.start_time!r} s, StopTime "
             f"{exp.stop_time!r} s, StepSize {exp.step_size!r} s).", "",
             "| reference | start values | what |", "|---|---|---|"]
    for ref in REFERENCE_SETS:
        if ref.folder == folder:
            start = ", ".join(f"`{k}` = {str(v).lower() if isinstance(v, bool) else repr(v)}"
                              for k, v in ref.start_values) or "(none)"
            lines.append(f"| `{ref.ref_file}` | {start} | {ref.description} |")
    return "\n".join(lines) + "\n"


def _replace_block(text: str, begin: str, end: str, body: str, where: str) -> str:
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError(f"{where}: markers {begin} ... {end} not found")
    return text[:i + len(begin)] + "\n" + body + text[j:]


def readme_text(folder: str, text: str, root: Path | None = None) -> str:
    """``text`` (a README) with its interface and references blocks regenerated."""
    where = f"{folder}/README.md"
    text = _replace_block(text, INTERFACE_BEGIN, INTERFACE_END, interface_table(load_interface(folder, root)), where)
    return _replace_block(text, REFERENCES_BEGIN, REFERENCES_END, _references_block(folder), where)


def update_readmes(root: Path | None = None) -> list[Path]:
    """Rewrite the generated blocks of every FMU README; return the READMEs that changed."""
    root = FMUS_ROOT if root is None else Path(root)
    changed = []
    for folder in FMU_FOLDERS:
        path = root / folder / "README.md"
        old = path.read_text(encoding="utf-8")
        new = readme_text(folder, old, root)
        if new != old:
            path.write_text(new, encoding="utf-8")
            changed.append(path)
    return changed


def readme_problems(root: Path | None = None) -> list[str]:
    """READMEs whose generated blocks differ from the declarations; [] if all are current."""
    root = FMUS_ROOT if root is None else Path(root)
    problems = []
    for folder in FMU_FOLDERS:
        path = root / folder / "README.md"
        if not path.is_file():
            problems.append(f"{path}: missing")
            continue
        text = path.read_text(encoding="utf-8")
        try:
            if readme_text(folder, text, root) != text:
                problems.append(f"{path}: generated blocks are out of date (python -m auvcosim.fmus.references --readme)")
        except ValueError as exc:
            problems.append(str(exc))
    return problems


def run_command(registry: Registry, argv: Sequence[str] | None = None, description: str = "") -> int:
    """The command line of a registry: write its files (and README blocks), or ``--check`` them."""
    parser = argparse.ArgumentParser(prog=f"python -m {registry.command}", description=description)
    group = parser.add_mutually_exclusive_group()
    if registry.readmes:
        group.add_argument("--readme", action="store_true", help="only rewrite the generated README blocks")
    group.add_argument("--check", action="store_true", help="report stale files (beyond the tolerance); "
                                                           "exit status 1 if any")
    args = parser.parse_args(argv)
    if args.check:
        checks = compare_files(registry_files(registry))
        problems = [f"{c.path}: {c.problem}" for c in checks if c.problem]
        problems += readme_problems() if registry.readmes else []
        for problem in problems:
            print(problem)
        print(check_summary(checks))
        return 1 if problems else 0
    changed = update_readmes() if registry.readmes else []
    if not getattr(args, "readme", False):
        changed += write_registry(registry)
    for path in changed:
        print(f"wrote {path}")
    return 0


# -- the five 3-DOF FMUs ----------------------------------------------------------------------------------

REGISTRY = Registry("auvcosim.fmus.references", REFERENCE_SETS, _INPUT_GENERATORS, _EMULATORS, readmes=True)


def reference_inputs(folder: str, root: Path | None = None) -> Table:
    """The ``_in.csv`` table of a 3-DOF FMU (:func:`registry_inputs`)."""
    return registry_inputs(REGISTRY, folder, root)


def reference_outputs(ref: ReferenceSet, inputs: Table | None = None, root: Path | None = None) -> Table:
    """The ``_ref.csv`` table of a 3-DOF reference set (:func:`registry_outputs`)."""
    return registry_outputs(REGISTRY, ref, inputs, root)


def expected_files(root: Path | None = None, folders: Sequence[str] = FMU_FOLDERS) -> dict[Path, str]:
    return registry_files(REGISTRY, root, folders)


def write_references(root: Path | None = None) -> list[Path]:
    return write_registry(REGISTRY, root)


def check_references(root: Path | None = None, folders: Sequence[str] = FMU_FOLDERS) -> list[str]:
    return check_registry(REGISTRY, root, folders)


def main(argv: Sequence[str] | None = None) -> int:
    return run_command(REGISTRY, argv, __doc__.split("\n")[0])


if __name__ == "__main__":
    sys.exit(main())
