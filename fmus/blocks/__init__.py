"""Pieces of FMU slaves that several blocks share: embedded into each FMU that uses them.

A slave imports this package as ``import auvcosim.fmus.blocks as blocks`` (and the part for its kind of block,
e.g. ``from auvcosim.fmus.blocks import sensing``) and lists ``"auvcosim.fmus.blocks"`` under ``embed`` in its
``fmu.toml``; the build copies it into the FMU's private package (``P.blocks``), so two FMUs in one process each
run their own copy (no module name is shared, see ``fmus/build.py``).

The package itself holds what needs no model: the guidance FMUs' declarations and the set-up-from-parameters
mixin. The parts import only the models their blocks use, so an FMU loads no model it does not run (a fresh
process instantiates the five FMUs ~30 ms sooner):

* :mod:`.sensing` -- the sensor FMUs' declarations, their configuration and the kept noise generators
  (:mod:`~auvcosim.models.sensors`, :mod:`~auvcosim.models.sensors6`), and the lever arm and gravity they share
  with the observers;
* :mod:`.observing` -- the observer FMUs' parameters and set-up (:mod:`~auvcosim.models.observers`);
* :mod:`.control` -- the controller FMUs' gains, modification and held-inputs logic
  (:mod:`~auvcosim.models.controllers`).
"""
from auvcosim.fmus.interface import Causality, Var, Variability, VarType, real_params

__all__ = ["LOS_SPEEDS", "REFERENCE_FILTERS", "LOS_POSITION", "LOS_WAYPOINT_OUTPUTS", "waypoints",
           "SetUpFromParameters"]

# -- declarations several FMUs share (the same names, ranges and texts in each) ------------------------------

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
