"""The way-point mission run in-process, no FMI: guidance -> controller -> plant at 2 Hz.

This is the baseline the co-simulation must reproduce. Timing of one communication step
k (t_k = k h, integer counter, no drift), k = 0 .. N with N = duration / h:

1. plant   : true state x(t_k) and the acceleration nu'(t_k^-) (evaluated with the input held
             over the previous step, tau_{k-1}; tau_{-1} = 0) -- the plant has no direct feedthrough;
2. sensors : sample the truth at t_k (sample-and-hold, bounded noise);
3. observer: outputs its estimate at t_k (built from samples up to t_k-1), then takes the
             measurement at t_k for the next step; the controller uses u^, v^ if ``use_observer``;
4. guidance: takes the measured x, y at t_k, gives the desired states at t_k;
5. controller: takes desired and measured/estimated states at t_k, gives tau_k and theta^_{k+1};
6. record everything at t_k; then the plant integrates [t_k, t_{k+1}] with tau_k held (ZOH).

A Gauss-Seidel master stepping plant -> sensors -> observer -> guidance -> controller keeps exactly
this timing (each discrete block computes its output from inputs sampled at the end of the master
step). Indices are taken over samples k = 1 .. N (800 samples for 400 s at 2 Hz), i.e. excluding
the initial condition at t = 0.
"""
from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np

from auvcosim.models import controllers as ctl
from auvcosim.models import guidance as gd
from auvcosim.models import observers as ob
from auvcosim.models import sensors as sn
from auvcosim.models.errors import ParameterError, check_range
from auvcosim.models.indices import performance_indices
from auvcosim.models.integration import IntegratorConfig, integrate_step
from auvcosim.models.params import NPSAUVParameters, parameter_set
from auvcosim.models.plant import nu_dot, vehicle_rhs
from auvcosim.orchestrator.cosim import limits

#: Default way-points [m] (x north, y east): a 5-leg loop whose LOS angle crosses +-pi on the
#: fourth leg, so the no-2-pi-jump handling is exercised by every default mission.
DEFAULT_WAYPOINTS = ((0.0, 0.0), (100.0, 0.0), (150.0, 100.0), (50.0, 150.0), (-50.0, 50.0), (0.0, 0.0))


class ObserverKind(enum.Enum):
    """The observer block's method (the block always runs; ``use_observer`` decides whether the
    controller uses its u^, v^ or the measured u, v). Values are the observer FMU's ``method``."""

    NONLINEAR = "nonlinear"    # observer (10)-(11) with gains (20), from positions and accelerations
    KALMAN = "kalman"          # Kalman-filter observer (12)-(17)
    ACC_FILTER = "acc-filter"  # observer (10)-(11) with the acceleration filter (25), no accelerometer

    @property
    def method(self) -> int:
        return list(ObserverKind).index(self)

    @classmethod
    def parse(cls, value) -> "ObserverKind":
        if isinstance(value, cls):
            return value
        try:
            return cls(str(value).lower())
        except ValueError:
            raise ParameterError(f"observer = {value!r} is not one of {[m.value for m in cls]}") from None


class ControllerCase(enum.Enum):
    """The paper's four cases (section 4.3) and the PD baseline tau = -K_D s (no model, no estimate)."""

    ASB_ADAPTIVE = ("asb", True)
    ASB_PERFECT = ("asb", False)
    DCAL_ADAPTIVE = ("dcal", True)
    DCAL_PERFECT = ("dcal", False)
    PD = ("pd", False)

    @property
    def label(self) -> str:
        law, adaptive = self.value
        if law == "pd":
            return "PD"
        return f"{law.upper()} {'adaptive' if adaptive else 'perfect'}"


#: The paper's four cases, in the column order of its Tables 1-2.
PAPER_CASES = (ControllerCase.ASB_ADAPTIVE, ControllerCase.ASB_PERFECT, ControllerCase.DCAL_ADAPTIVE,
               ControllerCase.DCAL_PERFECT)


#: Limits of one mission (checked before anything runs). A simulated second costs the plant 20
#: internal RK4 steps, so MAX_DURATION bounds the work whatever the communication step; MAX_STEPS
#: bounds the rows every recorder holds in memory (2e6 rows x 42 signals x 8 bytes = 0.67 GB).
MAX_DURATION = limits.MAX_DURATION   # [s] (1e6: 11.6 simulated days; the command line's limit too)
MAX_STEPS = 2_000_000  # communication steps per run


@dataclass(frozen=True)
class MissionConfig:
    """Everything that defines one in-process mission. Choices the paper does not state are
    defaults here and are recorded with every run (:attr:`MissionResult.config`)."""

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
        try:
            object.__setattr__(self, "observer", ObserverKind.parse(self.observer))
        except ParameterError as exc:
            problems.extend(exc.problems)
        ok = check_range("duration", self.duration, problems, lo=0.0, lo_open=True, hi=MAX_DURATION, unit="s")
        ok &= check_range("step", self.step, problems, lo=0.0, lo_open=True, hi=MAX_DURATION, unit="s")
        if ok and self.duration / self.step > MAX_STEPS:
            problems.append(f"duration = {self.duration!r} s at step = {self.step!r} s is "
                            f"{self.duration / self.step:.4g} steps, more than the limit of {MAX_STEPS} steps "
                            f"(every step is recorded in memory); use a longer step or a shorter duration")
        check_range("theta0_factor", self.theta0_factor, problems)
        if len(self.initial_state) != 6:
            problems.append(f"initial_state has {len(self.initial_state)} entries, expected 6 (x, y, psi, u, v, r)")
        if not problems and abs(self.duration / self.step - round(self.duration / self.step)) > 1e-9:
            problems.append(f"duration = {self.duration} s is not a whole number of steps of {self.step} s")
        if problems:
            raise ParameterError(problems, "mission configuration")

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.step))

    def vehicle(self) -> NPSAUVParameters:
        return parameter_set(self.parameter_set)

    def guidance(self) -> gd.GuidanceParameters:
        return gd.GuidanceParameters(waypoints=self.waypoints, u_c=self.u_c, v_c=self.v_c, rho0=self.rho0)

    def initial_theta(self) -> np.ndarray:
        theta = self.vehicle().theta
        if not self.controller.adaptive:
            return np.array(theta) if self.theta0 is None else ctl.initial_state(self.theta0)
        return ctl.initial_state(self.theta0 if self.theta0 is not None else self.theta0_factor * theta)

    def with_case(self, case: ControllerCase, **changes) -> "MissionConfig":
        from dataclasses import replace

        law, adaptive = case.value
        return replace(self, controller=replace(self.controller, law=law, adaptive=adaptive), **changes)


#: Recorded signal names, in column order.
SIGNALS = (("t",) + ("x", "y", "psi", "u", "v", "r", "u_dot", "v_dot", "r_dot")
           + sn.MEASUREMENT_NAMES
           + ("psi_d", "r_d", "rdot_d", "u_d", "udot_d", "v_d", "vdot_d", "wp_index", "finished")
           + ("tau_X", "tau_Y", "tau_N") + ctl.STATE_NAMES
           + ("u_hat", "v_hat", "x_hat", "y_hat"))


@dataclass
class MissionResult:
    config: MissionConfig
    signals: dict = field(repr=False)
    indices: dict = field(default_factory=dict)
    wall_time: float = 0.0

    def __getitem__(self, name: str) -> np.ndarray:
        return self.signals[name]


#: The signals the J indices are computed from (true states; the measured variant adds the *_m ones).
INDEX_SIGNALS = ("u", "v", "r", "psi", "u_d", "v_d", "r_d", "psi_d", "tau_X", "tau_Y", "tau_N")


def mission_indices(sig: dict, first: int = 1, measured: bool = False) -> dict:
    """J indices over samples ``first`` .. end: true states against desired (default), or the
    *measured* states u_m, v_m, r_m, psi_m against desired (what a rig without ground truth computes)."""
    s = slice(first, None)
    m = "_m" if measured else ""
    tau = np.column_stack([sig["tau_X"][s], sig["tau_Y"][s], sig["tau_N"][s]])
    return performance_indices(sig["u" + m][s], sig["v" + m][s], sig["r" + m][s], sig["psi" + m][s],
                               sig["u_d"][s], sig["v_d"][s], sig["r_d"][s], sig["psi_d"][s], tau)


def run_closed_loop(cfg: MissionConfig = MissionConfig()) -> MissionResult:
    """Run one mission in-process and return all recorded signals and the four indices."""
    t_wall = time.perf_counter()
    p = cfg.vehicle()
    gp = cfg.guidance()
    h = cfg.step
    n = cfg.n_steps
    x = np.array(cfg.initial_state, dtype=float)
    acc = nu_dot(x[3:], np.zeros(3), p)
    sens = sn.sensor_initial_state(cfg.sensors)
    rng = sn.rng_from_words(sn.state_rng_words(sens))   # the sensors' generator, kept (its words are not needed)
    guid = None  # initialised from the first measured position (the guidance only sees measurements)
    theta = cfg.initial_theta()
    ctrl = cfg.controller
    if ctrl.modification is not ctl.Modification.NONE and ctrl.array("theta_bar") is None:
        # as the controller FMU (theta_bar_is_theta0): the modification pulls towards theta^(0)
        from dataclasses import replace as _replace

        ctrl = _replace(ctrl, theta_bar=tuple(theta))
    observer = ob.ObserverSetup(cfg.observer.method, cfg.observer_gains, cfg.kalman, cfg.sensors.r_a, cfg.sensors.g)
    # The observer starts at the true initial velocity and position: with K10 = 0.001 I an initial
    # velocity error decays with a 1000 s time constant (poles -0.001, -0.999 1/s).
    obs = observer.initial_state((x[3], x[4], 0.0), (x[0], x[1], 0.0))
    rec = np.empty((n + 1, len(SIGNALS)))
    for k in range(n + 1):
        t = k * h
        sens, meas = sn.sensor_step_with(sens, sn.truth_vector(x, acc), t, cfg.sensors, rng)
        # observer: the estimate at t_k (from samples up to t_k-1), then the step with the sample at t_k
        u_c, v_c = (obs[0], obs[1]) if cfg.use_observer else (meas[3], meas[4])
        obs_next = observer.step(obs, (meas[0], meas[1], 0.0), (0.0, 0.0, meas[2]), (0.0, 0.0, meas[5]), meas[6:9], h)
        if guid is None:
            guid = gd.initial_guidance_state(gp, x[2], x[3], x[4], meas[0], meas[1])
        guid, des = gd.guidance_step(guid, meas[0], meas[1], h, gp)
        desired = des[:7]
        measured = (meas[2], u_c, v_c, meas[5])
        theta_next, tau, _ = ctl.controller_step(theta, desired, measured, h, ctrl)
        rec[k, 0] = t
        rec[k, 1:7] = x
        rec[k, 7:10] = acc
        rec[k, 10:19] = meas
        rec[k, 19:28] = des[:9]
        rec[k, 28:31] = tau
        rec[k, 31:39] = theta
        rec[k, 39:43] = (obs[0], obs[1], obs[3], obs[4])
        theta = theta_next
        obs = obs_next
        if k < n:
            x = integrate_step(vehicle_rhs, t, x, h, tau, p, cfg.integrator)
            acc = nu_dot(x[3:], tau, p)
    sig = {name: rec[:, i].copy() for i, name in enumerate(SIGNALS)}
    return MissionResult(cfg, sig, mission_indices(sig), time.perf_counter() - t_wall)


def run_four_cases(base: MissionConfig = MissionConfig()) -> dict:
    """The paper's four controller cases on one mission; returns {case: MissionResult}."""
    return {case: run_closed_loop(base.with_case(case)) for case in PAPER_CASES}
