"""The sensor FMUs' shared pieces (:mod:`auvcosim.fmus.blocks`): their noise bounds, switches, seed and sampling
declarations, their configuration from the parameters, and the noise generators kept between reads; the lever
arm and gravity they share with the observer FMUs."""
import math

from auvcosim.fmus.interface import Causality, LazyArray, Var, Variability, VarType, real_params
from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6

__all__ = ["LEVER_ARM_AND_GRAVITY", "PLANAR_NOISE_BOUNDS", "SENSOR_SWITCHES", "SEED", "SAMPLING", "sensor_config",
           "sensor6_config", "kept_generators_state", "KeptGenerators"]

_P, _FIXED = Causality.parameter, Variability.fixed
_DEFAULT_SENSORS = sn.SensorConfig()

#: the accelerometer lever arm r_a (4) and gravity g of g1(q) (6): sensors and observers
LEVER_ARM_AND_GRAVITY = real_params([
    ("r_a_x", 0.0, "m", "accelerometer lever arm x_a, (4)", -100.0, 100.0),
    ("r_a_y", 0.0, "m", "accelerometer lever arm y_a, (4)", -100.0, 100.0),
    ("r_a_z", 0.0, "m", "accelerometer lever arm z_a, (4)", -100.0, 100.0),
    ("g", sn.G_DEFAULT, "m/s2", "gravity in g1(q), (6)", 0.0, 100.0),
])

#: the sensor FMUs' noise switches: all noise, then each channel of the planar set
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
    def with_words(kept):   # -> the state array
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
