"""What defines one mission, for both DOF sets: the one configuration module that the in-process loop
(:mod:`.closed_loop`) and the FMU system (:mod:`.auv_system`) read.

* :class:`MissionConfig` -- the paper's planar mission (3 DOF: x, y, psi; u, v, r) on a 3-DOF
  parameter set (``"paper"``, ``"healey_lienard"``), the 8-parameter theta of the paper;
* :class:`Mission6Config` -- the 6-DOF mission (eta, nu; 12 states) on a 6-DOF parameter set (the
  NPS AUV II set :data:`SIXDOF_SET` of :mod:`auvcosim.models.npsauv6`, or the 6-DOF embedding of a 3-DOF
  set), its plant the Appendix-A model itself (``plant = "appendix_a"``) or the full Healey & Lienard
  equations (``"healey_lienard"``, the true vehicle). The default is the diving-and-steering mission:
  dive to 10 m, a zig-zag with depth changes, climb (:data:`DIVE_WAYPOINTS`); u, v velocity controlled
  and z, phi, theta, psi position controlled. :meth:`Mission6Config.from_3dof` is the planar mission of
  a 3-DOF configuration through the 6-DOF code path (the embedding :func:`sixdof_from_nps`, way-points at
  depth 0, no noise on the added channels): it gives the 3-DOF loop's indices to rounding (a test oracle).

Both carry the same run limits (:data:`MAX_DURATION`, :data:`MAX_STEPS`), the observer choice
(:class:`ObserverKind`), the controller case (:class:`ControllerCase`) and ``dof``, which selects the
DOF layout (:mod:`.layout`) every other module reads. Choices the paper does not state are defaults
here and are recorded with every run (:attr:`MissionResult.config`).

6-DOF integration: classical RK4 with 0.1 s sub-steps (five per sample) by default; on the ASB-adaptive
diving mission the seven indices are then within 2e-6 (relative) of a 0.0125 s reference, for both
plants (measured; 0.25 s gives 8e-5, 0.5 s 1e-3). The planar mission of a 3-DOF set keeps that set's
integrator settings (0.05 s), so that it is the 3-DOF loop's computation.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace

import numpy as np

from auvcosim.models import control6 as c6
from auvcosim.models import controllers as ctl
from auvcosim.models import guidance as gd
from auvcosim.models import guidance6 as g6
from auvcosim.models import observers as ob
from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6
from auvcosim.models.errors import ParameterError, check_range, parse_enum
from auvcosim.models.integration import IntegratorConfig
from auvcosim.models.npsauv6 import SIXDOF_SET, Plant6, plant6_functions, sixdof_parameter_set
from auvcosim.models.params import NPSAUVParameters, parameter_set
from auvcosim.models.regressor6 import RegressorStructure
from auvcosim.models.sixdof import STATE_NAMES as STATE6_NAMES
from auvcosim.models.sixdof import SixDOFParameters, sixdof_from_nps
from auvcosim.orchestrator.cosim import limits

#: Default way-points [m] (x north, y east): a 5-leg loop whose LOS angle crosses +-pi on the
#: fourth leg, so the no-2-pi-jump handling is exercised by every default mission.
DEFAULT_WAYPOINTS = ((0.0, 0.0), (100.0, 0.0), (150.0, 100.0), (50.0, 150.0), (-50.0, 50.0), (0.0, 0.0))

#: The diving-and-steering mission [m] (x north, y east, z down): dive to 10 m on the first leg, a
#: zig-zag down to 20 m and back to 10 m, climb to 5 m on the last leg. 312 m of legs, finished in
#: about 330 s at 1 m/s (the heading reference, w_n = 0.1 rad/s, needs legs this long to settle).
DIVE_WAYPOINTS = ((0.0, 0.0, 0.0), (70.0, 0.0, 10.0), (140.0, 50.0, 20.0), (210.0, 0.0, 10.0), (280.0, 0.0, 5.0))

#: The 3-DOF state (the plant's x0..r0) and the 6-DOF state (eta, nu), the initial_state entries.
STATE3_NAMES = ("x", "y", "psi", "u", "v", "r")
STATE_NAMES = {3: STATE3_NAMES, 6: STATE6_NAMES}

#: Gains of the 6-DOF mission. Surge, sway, yaw: the paper's Lambda = 0.1, K_D = 5000. Heave and pitch
#: (the paper is silent): K_D = 0.55 M_ii, the bandwidth K_D / M of the paper's yaw channel
#: (5000 / 9147 kg m^2), rounded -- 13000 N s/m, 27000 N m s -- and Lambda = 0.3 1/s: with the paper's
#: 5000 and 0.1 the destabilising Munk pitch moment (about 7400 N m per m/s of w at 1 m/s) beats
#: DCAL's K_p = Lambda K_D = 500 N m/rad and the perfect-model DCAL mission has J_theta ~ 10^3 deg^2
#: (measured, 200 s); roll keeps 5000 and 0.1 (its bandwidth 5000 / 4129 is already high).
MISSION6_LAMBDA = (0.1, 0.1, 0.3, 0.1, 0.3, 0.1)
MISSION6_K_D = (5000.0, 5000.0, 13000.0, 5000.0, 27000.0, 5000.0)
MISSION6_CONTROLLER = c6.Controller6Config(Lambda=MISSION6_LAMBDA, K_D=MISSION6_K_D)


class ObserverKind(enum.Enum):
    """The observer block's method by the name a scenario file and the command line use, made from
    :class:`auvcosim.models.observers.ObserverMethod` (NONLINEAR "nonlinear", KALMAN "kalman", ACC_FILTER
    "acc-filter"): the block always runs; ``use_observer`` decides whether the controller uses its u^, v^
    (and w^) or the measured ones. ``method`` is the observer FMUs' integer ``method``."""

    _ignore_ = ("_kinds", "_method")
    _kinds = vars()
    for _method in ob.ObserverMethod:
        _kinds[_method.name] = _method.label

    @property
    def method(self) -> int:
        return int(ob.ObserverMethod.parse(self.value))

    @classmethod
    def parse(cls, value) -> "ObserverKind":
        return parse_enum(cls, value, "observer")


class ControllerCase(enum.Enum):
    """The controller cases, made from the laws of :data:`auvcosim.models.controllers.LAW_CODES`: each law
    with an estimate adaptive and perfect (the paper's four cases of section 4.3: ASB_ADAPTIVE, ASB_PERFECT,
    DCAL_ADAPTIVE, DCAL_PERFECT), a law without one once (the PD baseline tau = -K_D s: PD). The value is
    (law, adaptive); a new law in ``models/controllers.py`` is a case here by itself."""

    _ignore_ = ("_cases", "_law", "_adaptive")
    _cases = vars()
    for _law in ctl.LAW_CODES:
        for _adaptive in ((True, False) if _law.has_estimate else (False,)):
            _cases[_law.name + (("_ADAPTIVE" if _adaptive else "_PERFECT") if _law.has_estimate else "")] = (
                _law.value, _adaptive)

    @property
    def label(self) -> str:
        law, adaptive = self.value
        if not ctl.ControlLaw(law).has_estimate:
            return law.upper()
        return f"{law.upper()} {'adaptive' if adaptive else 'perfect'}"

    @property
    def key(self) -> str:
        """The command-line name (``asb_adaptive``, ..., ``pd``)."""
        return self.name.lower()


#: The paper's four cases, in the column order of its Tables 1-2.
PAPER_CASES = (ControllerCase.ASB_ADAPTIVE, ControllerCase.ASB_PERFECT, ControllerCase.DCAL_ADAPTIVE,
               ControllerCase.DCAL_PERFECT)


#: Limits of one mission (checked before anything runs). A simulated second costs the plant 20
#: internal RK4 steps, so MAX_DURATION bounds the work whatever the communication step; MAX_STEPS
#: bounds the rows every recorder holds in memory (2e6 rows x 42 signals x 8 bytes = 0.67 GB).
MAX_DURATION = limits.MAX_DURATION   # [s] (1e6: 11.6 simulated days; the command line's limit too)
MAX_STEPS = 2_000_000  # communication steps per run


def _common_problems(cfg, problems: list) -> None:
    """The checks both configurations share: observer, run length and step, theta0_factor, the length
    of the initial state (one entry per state of the DOF set)."""
    try:
        object.__setattr__(cfg, "observer", ObserverKind.parse(cfg.observer))
    except ParameterError as exc:
        problems.extend(exc.problems)
    ok = check_range("duration", cfg.duration, problems, lo=0.0, lo_open=True, hi=MAX_DURATION, unit="s")
    ok &= check_range("step", cfg.step, problems, lo=0.0, lo_open=True, hi=MAX_DURATION, unit="s")
    if ok and cfg.duration / cfg.step > MAX_STEPS:
        problems.append(f"duration = {cfg.duration!r} s at step = {cfg.step!r} s is "
                        f"{cfg.duration / cfg.step:.4g} steps, more than the limit of {MAX_STEPS} steps "
                        f"(every step is recorded in memory); use a longer step or a shorter duration")
    check_range("theta0_factor", cfg.theta0_factor, problems)
    names = STATE_NAMES[cfg.dof]
    if len(cfg.initial_state) != len(names):
        problems.append(f"initial_state has {len(cfg.initial_state)} entries, expected {len(names)} "
                        f"({', '.join(names)})")
    if ok and not problems and abs(cfg.duration / cfg.step - round(cfg.duration / cfg.step)) > 1e-9:
        problems.append(f"duration = {cfg.duration} s is not a whole number of steps of {cfg.step} s")


class _Mission:
    """What both configurations offer (``dof`` is a class constant of each)."""

    dof: int

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.step))

    def with_case(self, case: ControllerCase, **changes):
        law, adaptive = case.value
        return replace(self, controller=replace(self.controller, law=law, adaptive=adaptive), **changes)

    def theta_bar_default(self, theta0):
        """The controller configuration with the modification's prior theta_bar = theta^(0) when a
        modification is active and no theta_bar is given (as the controller FMUs' theta_bar_is_theta0)."""
        c = self.controller
        if c.modification is not ctl.Modification.NONE and c.array("theta_bar") is None:
            return replace(c, theta_bar=tuple(theta0))
        return c


@dataclass(frozen=True)
class MissionConfig(_Mission):
    """Everything that defines one planar (3-DOF) mission."""

    dof = 3

    parameter_set: str = "paper"
    controller: ctl.ControllerConfig = ctl.ControllerConfig()
    theta0_factor: float = 0.5            # adaptive cases start from theta^(0) = factor * theta_true
    theta0: tuple | None = None           # explicit theta^(0) overrides the factor
    waypoints: tuple = DEFAULT_WAYPOINTS
    u_c: float = 1.0                      # commanded surge speed [m/s] (2 m/s can destabilise DCAL: docs/paper-notes.md)
    v_c: float = 0.0                      # commanded sway speed [m/s]
    rho0: float = 10.0                    # circle of acceptance radius [m]
    initial_state: tuple = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # x, y, psi, u, v, r
    sensors: sn.SensorConfig = sn.NO_NOISE
    observer: ObserverKind = ObserverKind.NONLINEAR
    use_observer: bool = False            # controller uses u^, v^ (True) or the measured u, v (paper, False)
    observer_gains: ob.ObserverGains = ob.PAPER_GAINS
    kalman: ob.KalmanConfig = ob.KalmanConfig()
    duration: float = 400.0               # [s]
    step: float = 0.5                     # communication step h [s] (2 Hz)
    integrator: IntegratorConfig = IntegratorConfig()

    def __post_init__(self):
        problems: list[str] = []
        _common_problems(self, problems)
        if problems:
            raise ParameterError(problems, "mission configuration")

    def vehicle(self) -> NPSAUVParameters:
        return parameter_set(self.parameter_set)

    def guidance(self) -> gd.GuidanceParameters:
        return gd.GuidanceParameters(waypoints=self.waypoints, u_c=self.u_c, v_c=self.v_c, rho0=self.rho0)

    def true_theta(self) -> np.ndarray:
        return np.array(self.vehicle().theta)

    def initial_theta(self) -> np.ndarray:
        theta = self.vehicle().theta
        if not self.controller.adaptive:
            return np.array(theta) if self.theta0 is None else ctl.initial_state(self.theta0)
        return ctl.initial_state(self.theta0 if self.theta0 is not None else self.theta0_factor * theta)

    @property
    def n_theta(self) -> int:
        return len(ctl.STATE_NAMES)


@dataclass(frozen=True)
class Mission6Config(_Mission):
    """Everything that defines one 6-DOF mission (module docstring). ``controller.Gamma`` may be a
    scalar or one entry per parameter of the set."""

    dof = 6

    parameter_set: str = SIXDOF_SET
    plant: Plant6 = Plant6.APPENDIX_A
    controller: c6.Controller6Config = MISSION6_CONTROLLER
    theta0_factor: float = 0.8            # adaptive cases start from a 20 % prior error (as the reproduction)
    theta0: tuple | None = None
    waypoints: tuple = DIVE_WAYPOINTS     # (x, y, z) [m], z down
    u_c: float = 1.0
    v_c: float = 0.0
    rho0: float = 10.0
    theta_max: float = math.radians(15.0)  # largest pitch reference [rad]
    initial_state: tuple = (0.0,) * 12    # x, y, z, phi, theta, psi, u, v, w, p, q, r
    sensors: s6.Sensor6Config = s6.Sensor6Config()
    observer: ObserverKind = ObserverKind.NONLINEAR
    use_observer: bool = False            # controller uses u^, v^, w^ (True) or the measured u, v, w
    observer_gains: ob.ObserverGains = ob.PAPER_GAINS
    kalman: ob.KalmanConfig = ob.KalmanConfig()
    duration: float = 400.0
    step: float = 0.5
    integrator: IntegratorConfig = IntegratorConfig(max_step=0.1)   # 5 RK4 sub-steps (module docstring)
    vehicle_params: SixDOFParameters = field(init=False, repr=False, compare=False)
    structure: RegressorStructure = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        problems: list[str] = []
        _common_problems(self, problems)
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
        if problems:
            raise ParameterError(problems, "6-DOF mission configuration")
        object.__setattr__(self, "vehicle_params", p)
        object.__setattr__(self, "structure", RegressorStructure.of(p))

    def guidance(self) -> g6.Guidance6Parameters:
        return g6.Guidance6Parameters(waypoints=self.waypoints, u_c=self.u_c, v_c=self.v_c, rho0=self.rho0,
                                      theta_max=self.theta_max)

    @property
    def n_theta(self) -> int:
        return self.structure.size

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


#: The configuration class of each DOF set.
MISSION_CLASSES = {3: MissionConfig, 6: Mission6Config}


@dataclass
class MissionResult:
    """One mission's recorded signals (in-process names, ``"t"`` first) and its indices (the four J of
    the paper; seven in 6 DOF), in-process or through the FMUs."""

    config: MissionConfig | Mission6Config
    signals: dict = field(repr=False)
    indices: dict = field(default_factory=dict)
    wall_time: float = 0.0

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]
