"""Pieces of FMU slaves that several blocks share: embedded into each FMU that uses them.

A slave imports this module as ``import auvcosim.fmus.blocks as blocks`` and lists ``"auvcosim.fmus.blocks"`` under
``embed`` in its ``fmu.toml``; the build copies it into the FMU's private package (``P.blocks``), so two FMUs in
one process each run their own copy (no module name is shared, see ``fmus/build.py``).
"""
import math

import numpy as np

from auvcosim.fmus.interface import Causality, LazyArray, Var, Variability, VarType, array_vars, real_params
from auvcosim.models import controllers as ctl
from auvcosim.models import observers as ob
from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6

__all__ = ["LEVER_ARM_AND_GRAVITY", "OBSERVER_PARAMETERS", "PLANAR_NOISE_BOUNDS", "SENSOR_SWITCHES", "sensor_config",
           "sensor6_config", "SEED", "SAMPLING", "dcal_gain_vars",
           "modification_vars", "law_options", "observer_setup", "SetUpFromParameters", "HeldInputsController", "kept_generators_state", "KeptGenerators"]

_P, _FIXED = Causality.parameter, Variability.fixed
_XYZ = ("x", "y", "z")

# -- declarations several FMUs share (the same names, ranges and texts in each) ------------------------------

#: the accelerometer lever arm r_a (4) and gravity g of g1(q) (6): sensors and observers
LEVER_ARM_AND_GRAVITY = real_params([
    ("r_a_x", 0.0, "m", "accelerometer lever arm x_a, (4)", -100.0, 100.0),
    ("r_a_y", 0.0, "m", "accelerometer lever arm y_a, (4)", -100.0, 100.0),
    ("r_a_z", 0.0, "m", "accelerometer lever arm z_a, (4)", -100.0, 100.0),
    ("g", ob.G_DEFAULT, "m/s2", "gravity in g1(q), (6)", 0.0, 100.0),
])

_K = ob.KalmanConfig()
#: the observer FMUs' parameters before their initial estimates: the method, the gains (20)/(25), the Kalman
#: noise model, r_a and g
OBSERVER_PARAMETERS = (
    Var("method", _P, _FIXED, VarType.Integer, 0, min=0, max=len(ob.ObserverMethod) - 1,
        description="0 = nonlinear observer (10)-(11), 1 = Kalman filter (12)-(17), 2 = nonlinear with filter (25)"),
    *array_vars("K10", [0.001] * 3, _P, _FIXED, units="1/s2", labels=_XYZ, min=1e-12, max=1e6,
                description="diagonal of K10, eq. (20) (paper: 0.001 I)"),
    *array_vars("K20", [1.0] * 3, _P, _FIXED, units="1/s", labels=_XYZ, min=1e-12, max=1e6,
                description="diagonal of K20, eq. (20) (paper: 1.0 I)"),
    *real_params([("T", 10.0, "s", "low-pass time constant of filter (25)", 1e-6, 1e6)]),
    *array_vars("K00", [0.1] * 3, _P, _FIXED, units="1/s2", labels=_XYZ, min=1e-12, max=1e6,
                description="diagonal of K00 of filter (25), K0 = K00 / T"),
    *array_vars("Q", [float(q) for q in np.diag(_K.Q_m)], _P, _FIXED, labels=ob.OBSERVER_STATE_NAMES,
                min=0.0, max=1e6, description="diagonal of the Kalman process-noise density Q"),
    *array_vars("R", [float(r) for r in np.diag(_K.R_m)], _P, _FIXED, units="m2", labels=_XYZ,
                min=1e-12, max=1e6, description="diagonal of the Kalman position-noise covariance R"),
    *array_vars("P0", [float(p) for p in np.diag(_K.P0_m)], _P, _FIXED, labels=ob.OBSERVER_STATE_NAMES,
                min=0.0, max=1e9, description="diagonal of the initial Kalman covariance P(0)"),
    *LEVER_ARM_AND_GRAVITY,
)

#: the sensor FMUs' noise switches: all noise, then each channel of the planar set
_DEFAULT_SENSORS = sn.SensorConfig()
#: the noise bounds of the nine planar channels (both sensor FMUs, in the order of ``sn.NOISE_CHANNELS``)
PLANAR_NOISE_BOUNDS = real_params([
    ("bound_x", 0.0, "m", "position noise bound |eta_x| (observer study: 1.0)", 0.0, 1e3),
    ("bound_y", 0.0, "m", "position noise bound |eta_y| (observer study: 1.0)", 0.0, 1e3),
    ("bound_psi", _DEFAULT_SENSORS.bound_psi, "rad", "heading noise bound |eta_psi|, (50)/(54): 1 deg", 0.0, math.pi),
    ("bound_u", _DEFAULT_SENSORS.bound_u, "m/s", "surge velocity noise bound |eta_u|, (51)", 0.0, 100.0),
    ("bound_v", _DEFAULT_SENSORS.bound_v, "m/s", "sway velocity noise bound |eta_v|, (52)", 0.0, 100.0),
    ("bound_r", _DEFAULT_SENSORS.bound_r, "rad/s", "yaw rate noise bound |eta_r|, (53): 0.1 deg/s", 0.0, 10.0),
    ("bound_ax", 0.0, "m/s2", "accelerometer noise bound, x", 0.0, 1e3),
    ("bound_ay", 0.0, "m/s2", "accelerometer noise bound, y", 0.0, 1e3),
    ("bound_az", 0.0, "m/s2", "accelerometer noise bound, z", 0.0, 1e3),
])
assert tuple(v.name for v in PLANAR_NOISE_BOUNDS) == tuple(f"bound_{c}" for c in sn.NOISE_CHANNELS)
SENSOR_SWITCHES = (
    Var("noise_enabled", _P, _FIXED, VarType.Boolean, True, description="master switch of all noise"),
    *(Var(f"enable_{c}", _P, _FIXED, VarType.Boolean, True, description=f"noise on channel {c}")
      for c in sn.NOISE_CHANNELS),
)
SEED = Var("seed", _P, _FIXED, VarType.Integer, 0, min=0, max=2 ** 31 - 1, description="PCG64 seed of the noise")
#: the sample period, r_a and g of the sensor FMUs
SAMPLING = (*real_params([("sample_period", 0.5, "s", "sample period T_s (2 Hz in the paper)", 1e-6, 1e6)]),
            *LEVER_ARM_AND_GRAVITY)


#: the guidance FMUs' commanded speeds, their reference models and pre-filters (36)-(41) with their start
LOS_SPEEDS = real_params([
    ("u_c", 1.0, "m/s", "commanded surge speed", -20.0, 20.0),
    ("v_c", 0.0, "m/s", "commanded sway speed", -20.0, 20.0),
])
REFERENCE_FILTERS = real_params([
    ("zeta", 1.0, "", "reference-model relative damping (36)", 1e-6, 100.0),
    ("w_n", 0.1, "rad/s", "reference-model natural frequency (36)", 1e-6, 100.0),
    ("T", 10.0, "s", "reference-model time constant (37)-(38)", 1e-6, 1e6),
    ("T_f", 10.0, "s", "pre-filter time constant (39)-(41)", 1e-6, 1e6),
    ("psi0", 0.0, "rad", "initial heading of the filters (the vehicle's)", None, None),
    ("u0", 0.0, "m/s", "initial surge speed of the filters (the vehicle's)", -20.0, 20.0),
    ("v0", 0.0, "m/s", "initial sway speed of the filters (the vehicle's)", -20.0, 20.0),
])
#: the measured position the LOS guidance (42)-(43) samples, and its way-point outputs
LOS_POSITION = (
    Var("x_m", Causality.input, Variability.continuous, VarType.Real, 0.0, unit="m", description="measured north position"),
    Var("y_m", Causality.input, Variability.continuous, VarType.Real, 0.0, unit="m", description="measured east position"),
)
LOS_WAYPOINT_OUTPUTS = (
    Var("wp_index", Causality.output, Variability.discrete, VarType.Integer, 0, depends_on=("x_m", "y_m"),
        description="active way-point (0-based); n_waypoints once the last one is accepted"),
    Var("finished", Causality.output, Variability.discrete, VarType.Boolean, False, depends_on=("x_m", "y_m"),
        description="true once the last way-point is accepted (the heading command is then held)"),
    Var("psi_c", Causality.output, Variability.continuous, VarType.Real, 0.0, unit="rad", depends_on=("x_m", "y_m"),
        description="LOS commanded heading (42), wrapped to [-pi, pi]"),
)


def waypoints(slave, axes: str) -> tuple:
    """The first ``n_waypoints`` way-points of a guidance FMU as float tuples of its ``wp_<axis>`` arrays."""
    n = slave.n_waypoints
    return tuple(tuple(float(c) for c in point) for point in zip(*(getattr(slave, f"wp_{a}")[:n] for a in axes)))


def dcal_gain_vars(n: int, labels) -> tuple:
    """``dcal_paper_gains`` and DCAL's own diagonals K_p, K_d, K_f of an ``n``-DOF controller FMU."""
    return (
        Var("dcal_paper_gains", _P, _FIXED, VarType.Boolean, True,
            description="DCAL: true -> K_p = Lambda K_D, K_d = K_D (33)-(34); false -> the K_p, K_d below"),
        *array_vars("K_p", [500.0] * n, _P, _FIXED, labels=labels, min=0.0, max=1e12,
                    description="DCAL position gain diagonal (used when dcal_paper_gains is false)"),
        *array_vars("K_d", [5000.0] * n, _P, _FIXED, labels=labels, min=1e-9, max=1e12,
                    description="DCAL velocity gain diagonal (used when dcal_paper_gains is false)"),
        *array_vars("K_f", [0.0] * n, _P, _FIXED, labels=labels, min=0.0, max=1e12,
                    description="DCAL nonlinear gain diagonal K_f, (35): 0"),
    )


def modification_vars(description: str, theta_bar, **theta_labels) -> tuple:
    """The robust modification of a controller FMU's update law: its code (``description`` says them), gain,
    and prior ``theta_bar`` (start values; ``theta_labels``: the labels/units of its elements)."""
    return (
        Var("modification", _P, _FIXED, VarType.Integer, 0, min=0, max=len(ctl.MODIFICATION_CODES) - 1,
            description=description),
        *real_params([("mod_gain", 0.0, "", "gain of the sigma- or e1-modification", 0.0, 1e9)]),
        Var("theta_bar_is_theta0", _P, _FIXED, VarType.Boolean, True,
            description="the modification pulls towards theta0 (true) or towards theta_bar (false)"),
        *array_vars("theta_bar", theta_bar, _P, _FIXED, description="prior estimate of the modification",
                    **theta_labels),
    )

_OBSERVER_DIAGONALS = ("K10", "K20", "K00", "Q", "R", "P0")


def observer_setup(slave) -> ob.ObserverSetup:
    """The :class:`~auvcosim.models.observers.ObserverSetup` of an observer FMU's parameters (``method``, ``T``,
    the diagonals ``K10 K20 K00 Q R P0``, the lever arm ``r_a_x/y/z`` and ``g``), shared by the instances of a
    process with the same values (:func:`~auvcosim.models.observers.cached_setup`)."""
    return ob.cached_setup(slave.method, slave.T,
                           *(np.asarray(getattr(slave, n), dtype=float).tobytes() for n in _OBSERVER_DIAGONALS),
                           np.array((slave.r_a_x, slave.r_a_y, slave.r_a_z), dtype=float).tobytes(),
                           np.array(slave.g, dtype=float).tobytes())


# -- set up from the parameters, again after a restore -------------------------------------------------------

class SetUpFromParameters:
    """A block whose ``_setup()`` derives from its parameters what its steps use, kept in the attributes
    ``DERIVED`` (the first one None until set up). The parameters come back with a restored FMU state and may
    differ from those the instance was set up with: the derived attributes are dropped then, and
    :meth:`_set_up` (called at the start of a step) makes them again. Mixed in before ``InterfaceSlave``."""

    DERIVED: tuple = ("_params",)

    def _set_up(self):
        if getattr(self, self.DERIVED[0], None) is None:   # restored from an FMU state into a fresh instance
            self._setup()

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        for name in self.DERIVED:
            vars(self).pop(name, None)


# -- controllers: the held inputs and the estimate kept for the next point ------------------------------------

def law_options(slave, n: int | None = None) -> dict:
    """The keyword arguments of a controller configuration (3- or 6-DOF) that come alike from a controller
    FMU's parameters: the law and modification of their codes, ``adaptive``, the diagonals Lambda, K_D, K_f,
    DCAL's own K_p, K_d (unless ``dcal_paper_gains``), ``mod_gain`` and the modification's prior (theta0 or
    theta_bar, the first ``n`` entries; None without a modification). Gamma is the caller's."""
    mod = ctl.modification_of_code(slave.modification)
    tbar = None
    if mod is not ctl.Modification.NONE:
        tbar = tuple((slave.theta0 if slave.theta_bar_is_theta0 else slave.theta_bar)[:n])
    kw = dict(law=ctl.law_of_code(slave.law), adaptive=bool(slave.adaptive), Lambda=tuple(slave.Lambda),
              K_D=tuple(slave.K_D), K_f=tuple(slave.K_f), modification=mod, mod_gain=slave.mod_gain, theta_bar=tbar)
    if not slave.dcal_paper_gains:
        kw.update(K_p=tuple(slave.K_p), K_d=tuple(slave.K_d))
    return kw


class HeldInputsController:
    """The communication-point logic of a controller FMU (mixed in before ``InterfaceSlave``).

    At every communication point the block samples its inputs (``held``, declared state, kept as the tuple
    read) and outputs tau computed with the estimate of this point; the same law call, with the size of the
    last doStep, also yields the estimate for the next point, which is kept (``_next``, a plain cache, valid
    while ``theta_hat`` -- read-only, a change means a new array -- and ``held`` are the very objects it was
    computed from), so that step() does not repeat the call when the next step has the same size.

    A subclass defines ``_setup()`` (sets ``_cfg``), ``_call(theta, inputs, h) -> (theta_next, tau, s)``,
    ``_theta_in()`` (the estimate the law takes, from ``theta_hat``) and ``_sample(theta)``, which calls
    :meth:`_keep` after setting its outputs.
    """

    held = LazyArray(lambda inputs: np.array(inputs, dtype=float))   # kept as the tuple read, between reads
    _cfg = None      # the law's configuration (_setup), None until set up
    _next = None     # (h, theta_hat, held's tuple, theta^ at the next point) of the last _sample
    _h_last = 0.5    # the size of the last doStep (a guess before the first)

    def _keep(self, inputs, theta_hat, h, theta_next):
        """Keep the sampled inputs and the next estimate (called by ``_sample``)."""
        self._held_src, self._held_arr = inputs, None
        self._next = (h, theta_hat, inputs, theta_next)

    def step(self, current_time, step_size):
        if self._cfg is None:   # restored from an FMU state into a fresh instance
            self._setup()
        cached = self._next
        if (cached is not None and cached[0] == step_size and cached[1] is self.theta_hat
                and cached[2] is self._held_src):
            theta = cached[3]
        else:
            theta, _, _ = self._call(self._theta_in(), self.held, step_size)
        self._h_last = step_size
        self._sample(theta)
        return True

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        # The parameters come back with the state and may differ from those this instance was initialised
        # with: drop the configuration derived from them, step() rebuilds it.
        vars(self).pop("_cfg", None)
        vars(self).pop("_next", None)


# -- sensors: the configuration of the parameters, the state kept with its noise generators -----------------

def sensor_config(get) -> sn.SensorConfig:
    """The planar sensor configuration of a sensor FMU's parameters, each read as ``get(name)`` (a slave's
    attribute, a reference set's value): bounds, switches, seed, sample period, r_a and g."""
    kw = {f"bound_{c}": get(f"bound_{c}") for c in sn.NOISE_CHANNELS}
    kw.update({f"enable_{c}": get(f"enable_{c}") for c in sn.NOISE_CHANNELS})
    return sn.SensorConfig(noise_enabled=get("noise_enabled"), seed=get("seed"), sample_period=get("sample_period"),
                           r_a=(get("r_a_x"), get("r_a_y"), get("r_a_z")), g=get("g"), **kw)


def sensor6_config(get) -> s6.Sensor6Config:
    """The 6-DOF sensor configuration of the sensors6 FMU's parameters (read as in :func:`sensor_config`)."""
    return s6.Sensor6Config(planar=sensor_config(get), enable_added=bool(get("enable_added")),
                            **{f"bound_{c}": get(f"bound_{c}") for c in s6.ADDED_CHANNELS})


def kept_generators_state(*words: slice) -> LazyArray:
    """The ``state`` descriptor of a sensor FMU that keeps (state, generator, ...) between reads: reading it
    writes each generator's words into its slice of the state (an array of the block's own making, which the
    sample step left with the words of the last restore)."""
    def with_words(kept) -> np.ndarray:
        state = kept[0]
        for w, rng in zip(words, kept[1:]):
            state[w] = sn.rng_state_to_words(rng)
        return state
    return LazyArray(with_words)


class KeptGenerators:
    """The sample logic of a sensor FMU (mixed in before ``InterfaceSlave``): between reads the block keeps
    (state, generators), the generators' states written into the state's words only when ``state`` is read
    (a get of state[i], the FMU state), not at every sample. Invariant: the kept generators are in the states
    the words of an up-to-date state hold.

    A subclass defines ``state = kept_generators_state(WORDS...)``, ``WORDS`` (the same slices), ``_config()``
    (cached in ``_cfg``), ``_initial_state(cfg)``, ``_measure(state, truth, t, cfg, *generators) -> (state,
    measurement)``, ``_get_truth(self)`` and ``_set_measurements(self, values)``.
    """

    WORDS: tuple = ()

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._t0 = float(start_time)

    def _sample(self, t):
        kept = self._state_src
        if kept is None:          # the state was assigned (initialisation, a restore): its words are the truth
            st = self.state
            kept = (st, *(sn.rng_from_words(st[w]) for w in self.WORDS))
        state, meas = self._measure(kept[0], self._get_truth(self), t, self._config(), *kept[1:])
        self._set_measurements(self, meas.tolist())   # plain float attributes
        self._state_src, self._state_arr = (state, *kept[1:]), None

    def initialize(self):
        self._cfg = None
        self.state = self._initial_state(self._config())
        self._sample(getattr(self, "_t0", 0.0))

    def step(self, current_time, step_size):
        self._sample(current_time + step_size)
        return True

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        # The parameters come back with the state and may differ from those this instance was initialised
        # with: drop the configuration derived from them, _config() rebuilds it.
        self._cfg = None
