"""The 6-DOF mission in-process, no FMI: 3-D guidance -> 6-DOF controller -> 6-DOF plant at 2 Hz.

The timing of one step is that of the 3-DOF loop (:mod:`.closed_loop`): at t_k the plant's state and
nu'(t_k^-) are sampled by the sensors; the observer gives its estimate at t_k and takes the sample;
the guidance takes the measured x, y; the controller takes the desired and measured states and
outputs tau_k (held over [t_k, t_k+1)); theta^ advances by forward Euler. Indices over k = 1..N.

Two kinds of mission:

* the 6-DOF mission (default, the item-1 NPS AUV II set of :mod:`auvcosim.models.npsauv6`): dive to
  10 m, a zig-zag with depth changes, climb (:data:`DIVE_WAYPOINTS`); u, v velocity controlled and
  z, phi, theta, psi position controlled; the plant is the Appendix-A model itself (``plant =
  "appendix_a"``) or the full Healey & Lienard equations (``"healey_lienard"``, the true vehicle);
* the planar mission of a 3-DOF parameter set through the 6-DOF code path
  (:meth:`Mission6Config.from_3dof`): the 6-DOF embedding of the set (:func:`sixdof_from_nps`),
  way-points at depth 0, no noise on the added channels (the paper's noise (50)-(53) has none); it
  gives the 3-DOF loop's indices to rounding (tested to 1e-9 relative).

Integration: classical RK4 with 0.1 s sub-steps (five per sample) by default; on the ASB-adaptive
diving mission the seven indices are then within 2e-6 (relative) of a 0.0125 s reference, for both
plants (measured; 0.25 s gives 8e-5, 0.5 s 1e-3). The planar mission of a 3-DOF set keeps that
set's integrator settings (0.05 s), so that it is the 3-DOF loop's computation.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from auvcosim.models import control6 as c6
from auvcosim.models import controllers as ctl
from auvcosim.models import guidance6 as g6
from auvcosim.models import observers as ob
from auvcosim.models import sensors6 as s6
from auvcosim.models.errors import ParameterError, check_range
from auvcosim.models.indices6 import performance_indices6
from auvcosim.models.integration import IntegratorConfig, integrate_step
from auvcosim.models.npsauv6 import SIXDOF_SET, Plant6, plant6_functions, sixdof_parameter_set
from auvcosim.models.regressor6 import RegressorStructure
from auvcosim.models.sixdof import SixDOFParameters, sixdof_from_nps

from .closed_loop import PAPER_CASES, ControllerCase, MissionConfig, ObserverKind

#: Gains of the 6-DOF mission. Surge, sway, yaw: the paper's Lambda = 0.1, K_D = 5000. Heave and pitch
#: (the paper is silent): K_D = 0.55 M_ii, the bandwidth K_D / M of the paper's yaw channel
#: (5000 / 9147 kg m^2), rounded -- 13000 N s/m, 27000 N m s -- and Lambda = 0.3 1/s: with the paper's
#: 5000 and 0.1 the destabilising Munk pitch moment (about 7400 N m per m/s of w at 1 m/s) beats
#: DCAL's K_p = Lambda K_D = 500 N m/rad and the perfect-model DCAL mission has J_theta ~ 10^3 deg^2
#: (measured, 200 s); roll keeps 5000 and 0.1 (its bandwidth 5000 / 4129 is already high).
MISSION6_LAMBDA = (0.1, 0.1, 0.3, 0.1, 0.3, 0.1)
MISSION6_K_D = (5000.0, 5000.0, 13000.0, 5000.0, 27000.0, 5000.0)
MISSION6_CONTROLLER = c6.Controller6Config(Lambda=MISSION6_LAMBDA, K_D=MISSION6_K_D)

#: The diving-and-steering mission [m] (x north, y east, z down): dive to 10 m on the first leg, a
#: zig-zag down to 20 m and back to 10 m, climb to 5 m on the last leg. 312 m of legs, finished in
#: about 330 s at 1 m/s (the heading reference, w_n = 0.1 rad/s, needs legs this long to settle).
DIVE_WAYPOINTS = ((0.0, 0.0, 0.0), (70.0, 0.0, 10.0), (140.0, 50.0, 20.0), (210.0, 0.0, 10.0), (280.0, 0.0, 5.0))


@dataclass(frozen=True)
class Mission6Config:
    """Everything that defines one in-process 6-DOF mission (choices the paper does not state are
    defaults here). ``controller.Gamma`` may be a scalar or one entry per parameter of the set."""

    parameter_set: str = SIXDOF_SET
    plant: Plant6 = Plant6.APPENDIX_A
    controller: c6.Controller6Config = MISSION6_CONTROLLER
    theta0_factor: float = 0.8            # adaptive cases start from a 20 % prior error (as the reproduction)
    theta0: tuple | None = None
    waypoints: tuple = DIVE_WAYPOINTS
    u_c: float = 1.0
    v_c: float = 0.0
    rho0: float = 10.0
    theta_max: float = math.radians(15.0)
    initial_state: tuple = (0.0,) * 12
    sensors: s6.Sensor6Config = s6.Sensor6Config()
    observer: ObserverKind = ObserverKind.NONLINEAR
    use_observer: bool = False
    observer_gains: ob.ObserverGains = ob.PAPER_GAINS
    kalman: ob.KalmanConfig = ob.KalmanConfig()
    duration: float = 400.0
    step: float = 0.5
    integrator: IntegratorConfig = IntegratorConfig(max_step=0.1)   # 5 RK4 sub-steps (module docstring)
    vehicle_params: SixDOFParameters = field(init=False, repr=False, compare=False)
    structure: RegressorStructure = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        problems: list[str] = []
        try:
            object.__setattr__(self, "observer", ObserverKind.parse(self.observer))
        except ParameterError as exc:
            problems.extend(exc.problems)
        try:
            object.__setattr__(self, "plant", Plant6.parse(self.plant))
        except ParameterError as exc:
            problems.extend(exc.problems)
        p = None
        try:
            p = sixdof_parameter_set(self.parameter_set)
        except ParameterError as exc:
            problems.extend(exc.problems)
        if p is not None and isinstance(self.plant, Plant6):
            try:
                plant6_functions(self.plant, self.parameter_set)
            except ParameterError as exc:
                problems.extend(exc.problems)
        check_range("duration", self.duration, problems, lo=0.0, lo_open=True, unit="s")
        check_range("step", self.step, problems, lo=0.0, lo_open=True, unit="s")
        check_range("theta0_factor", self.theta0_factor, problems)
        if len(self.initial_state) != 12:
            problems.append(f"initial_state has {len(self.initial_state)} entries, expected 12 (eta, nu)")
        if not problems and abs(self.duration / self.step - round(self.duration / self.step)) > 1e-9:
            problems.append(f"duration = {self.duration} s is not a whole number of steps of {self.step} s")
        if problems:
            raise ParameterError(problems, "6-DOF mission configuration")
        object.__setattr__(self, "vehicle_params", p)
        object.__setattr__(self, "structure", RegressorStructure.of(p))

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.step))

    def guidance(self) -> g6.Guidance6Parameters:
        return g6.Guidance6Parameters(waypoints=self.waypoints, u_c=self.u_c, v_c=self.v_c, rho0=self.rho0,
                                      theta_max=self.theta_max)

    def true_theta(self) -> np.ndarray:
        return self.structure.theta(self.vehicle_params)

    def initial_theta(self) -> np.ndarray:
        theta = self.true_theta()
        if self.theta0 is not None:
            arr = np.array(self.theta0, dtype=float)
            if arr.shape != theta.shape:
                raise ParameterError(f"theta0 has shape {arr.shape}, expected {theta.shape} "
                                     f"({', '.join(self.structure.names)})", "6-DOF mission configuration")
            return arr
        return np.array(theta) if not self.controller.adaptive else self.theta0_factor * theta

    def with_case(self, case: ControllerCase, **changes) -> "Mission6Config":
        law, adaptive = case.value
        return replace(self, controller=replace(self.controller, law=law, adaptive=adaptive), **changes)

    @classmethod
    def from_3dof(cls, cfg: MissionConfig) -> "Mission6Config":
        """The planar mission of a 3-DOF configuration through the 6-DOF code path (module docstring).

        Needs ``theta0`` unset (the factor is applied to the 6-DOF theta, whose planar entries are the
        3-DOF theta bit for bit)."""
        if cfg.theta0 is not None:
            raise ParameterError("from_3dof: an explicit 3-DOF theta0 is not mapped; use theta0_factor",
                                 "6-DOF mission configuration")
        p = sixdof_from_nps(cfg.vehicle())
        ctrl = c6.config_from_3dof(cfg.controller, RegressorStructure.of(p))
        x0, y0, psi0, u0, v0, r0 = cfg.initial_state
        return cls(parameter_set=cfg.parameter_set, controller=ctrl, theta0_factor=cfg.theta0_factor,
                   waypoints=tuple((float(a), float(b), 0.0) for a, b in cfg.waypoints), u_c=cfg.u_c, v_c=cfg.v_c,
                   rho0=cfg.rho0, initial_state=(x0, y0, 0.0, 0.0, 0.0, psi0, u0, v0, 0.0, 0.0, 0.0, r0),
                   sensors=s6.Sensor6Config(planar=cfg.sensors, enable_added=False), observer=cfg.observer,
                   use_observer=cfg.use_observer, observer_gains=cfg.observer_gains, kalman=cfg.kalman,
                   duration=cfg.duration, step=cfg.step, integrator=cfg.integrator)


def signal_names(structure: RegressorStructure) -> tuple:
    """Recorded signal names, in column order."""
    return (("t",) + s6.TRUTH6_NAMES + s6.MEASUREMENT6_NAMES + c6.DESIRED6_NAMES + ("wp_index", "finished")
            + tuple(f"tau_{n}" for n in "XYZKMN") + tuple(f"theta_hat{i + 1}" for i in range(structure.size))
            + ("u_hat", "v_hat", "w_hat", "x_hat", "y_hat", "z_hat"))


@dataclass
class Mission6Result:
    config: Mission6Config
    signals: dict = field(repr=False)
    indices: dict = field(default_factory=dict)
    wall_time: float = 0.0

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]


def mission6_indices(sig: dict, first: int = 1) -> dict:
    """The seven indices (:func:`performance_indices6`) over samples ``first`` .. end."""
    s = slice(first, None)
    stack = lambda names: np.column_stack([sig[n][s] for n in names])  # noqa: E731
    return performance_indices6(stack(s6.TRUTH6_NAMES[:6]), stack(s6.TRUTH6_NAMES[6:12]),
                                stack(c6.DESIRED6_NAMES), stack([f"tau_{n}" for n in "XYZKMN"]))


def run_closed_loop6(cfg: Mission6Config = Mission6Config()) -> Mission6Result:
    """Run one 6-DOF mission in-process; all recorded signals and the seven indices."""
    t_wall = time.perf_counter()
    p = cfg.vehicle_params
    S = cfg.structure
    rhs, acc_fn, pp = plant6_functions(cfg.plant, cfg.parameter_set)
    gp = cfg.guidance()
    h, n = cfg.step, cfg.n_steps
    x = np.array(cfg.initial_state, dtype=float)
    acc = acc_fn(x[:6], x[6:], np.zeros(6), pp)
    sens = s6.sensor6_initial_state(cfg.sensors)
    guid = None
    theta = cfg.initial_theta()
    ctrl = cfg.controller
    if ctrl.modification is not ctl.Modification.NONE and ctrl.array("theta_bar") is None:
        ctrl = replace(ctrl, theta_bar=tuple(theta))
    sp = cfg.sensors.planar
    observer = ob.ObserverSetup(cfg.observer.method, cfg.observer_gains, cfg.kalman, sp.r_a, sp.g)
    obs = observer.initial_state((x[6], x[7], x[8]), (x[0], x[1], x[2]))
    names = signal_names(S)
    rec = np.empty((n + 1, len(names)))
    nt = len(s6.TRUTH6_NAMES)
    i_meas = 1 + nt
    i_des = i_meas + s6.N6
    i_tau = i_des + 20
    i_th = i_tau + 6
    i_obs = i_th + S.size
    for k in range(n + 1):
        t = k * h
        sens, m = s6.sensor6_step(sens, s6.truth6_vector(x, acc), t, cfg.sensors)
        # m: x, y, psi, u, v, r, ax, ay, az, z, phi, theta, w, p, q
        eta_m = (m[0], m[1], m[9], m[10], m[11], m[2])
        if cfg.use_observer:
            vel = (obs[0], obs[1], obs[2])
        else:
            vel = (m[3], m[4], m[12])
        obs_next = observer.step(obs, (m[0], m[1], m[9]), (m[10], m[11], m[2]), (m[13], m[14], m[5]), m[6:9], h)
        if guid is None:
            guid = g6.initial_guidance6_state(gp, x[5], x[6], x[7], m[0], m[1], x[2], x[4])
        guid, hout, des = g6.guidance6_step(guid, m[0], m[1], h, gp)
        nu_m = (vel[0], vel[1], vel[2], m[13], m[14], m[5])
        theta_next, tau, _ = c6.controller6_step(theta, des, eta_m, nu_m, h, ctrl, p, S)
        rec[k, 0] = t
        rec[k, 1:13] = x
        rec[k, 13:19] = acc
        rec[k, i_meas:i_des] = m
        rec[k, i_des:i_des + 18] = des
        rec[k, i_des + 18] = hout.wp_index
        rec[k, i_des + 19] = hout.finished
        rec[k, i_tau:i_th] = tau
        rec[k, i_th:i_obs] = theta
        rec[k, i_obs:] = (obs[0], obs[1], obs[2], obs[3], obs[4], obs[5])
        theta, obs = theta_next, obs_next
        if k < n:
            x = integrate_step(rhs, t, x, h, tau, pp, cfg.integrator)
            acc = acc_fn(x[:6], x[6:], tau, pp)
    sig = {name: rec[:, i].copy() for i, name in enumerate(names)}
    return Mission6Result(cfg, sig, mission6_indices(sig), time.perf_counter() - t_wall)


def run_four_cases6(base: Mission6Config = Mission6Config()) -> dict:
    """The paper's four controller cases on one 6-DOF mission; {case: Mission6Result}."""
    return {case: run_closed_loop6(base.with_case(case)) for case in PAPER_CASES}
