"""Pieces of FMU slaves that several blocks share: embedded into each FMU that uses them.

A slave imports this module as ``import auvcosim.fmus.blocks as blocks`` and lists ``"auvcosim.fmus.blocks"`` under
``embed`` in its ``fmu.toml``; the build copies it into the FMU's private package (``P.blocks``), so two FMUs in
one process each run their own copy (no module name is shared, see ``fmus/build.py``).
"""
import numpy as np

from auvcosim.fmus.interface import LazyArray
from auvcosim.models import observers as ob
from auvcosim.models import sensors as sn

__all__ = ["observer_setup", "HeldInputsController", "kept_generators_state", "KeptGenerators"]

_OBSERVER_DIAGONALS = ("K10", "K20", "K00", "Q", "R", "P0")


def observer_setup(slave) -> ob.ObserverSetup:
    """The :class:`~auvcosim.models.observers.ObserverSetup` of an observer FMU's parameters (``method``, ``T``,
    the diagonals ``K10 K20 K00 Q R P0``, the lever arm ``r_a_x/y/z`` and ``g``), shared by the instances of a
    process with the same values (:func:`~auvcosim.models.observers.cached_setup`)."""
    return ob.cached_setup(slave.method, slave.T,
                           *(np.asarray(getattr(slave, n), dtype=float).tobytes() for n in _OBSERVER_DIAGONALS),
                           np.array((slave.r_a_x, slave.r_a_y, slave.r_a_z), dtype=float).tobytes(),
                           np.array(slave.g, dtype=float).tobytes())


# -- controllers: the held inputs and the estimate kept for the next point ------------------------------------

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


# -- sensors: the state kept with its noise generators --------------------------------------------------------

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
