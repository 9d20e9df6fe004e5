"""Reference FMU: a prescribed heading profile in place of the guidance, for the observer study.

Section 3.4 of the paper drives the vehicle with psi(t) = A sin(w t), r(t) = A w cos(w t). This
block outputs the same desired-state signals as the guidance FMU -- psi_d = A sin(w t),
r_d = A w cos(w t), rdot_d = -A w^2 sin(w t), u_d = u_c, v_d = v_c (udot_d = vdot_d = 0) -- so it can
replace the guidance in the system (a component swap). Outputs at a communication point t are
the profile at t; there are no inputs. Defaults: A = 0.5 rad, w = 0.03 rad/s (the paper), u_c = 1 m/s.
"""
import math


from auvcosim.fmus.interface import Causality, InterfaceSlave, Var, Variability, VarType, real_params

_REFERENCE = ("psi_d", "r_d", "rdot_d", "u_d", "udot_d", "v_d", "vdot_d")
_UNITS = ("rad", "rad/s", "rad/s2", "m/s", "m/s2", "m/s", "m/s2")

INTERFACE = (
    *real_params([
        ("amplitude", 0.5, "rad", "heading amplitude A (paper 3.4: 0.5 rad)", -math.pi, math.pi),
        ("omega", 0.03, "rad/s", "heading frequency w (paper 3.4: 0.03 rad/s)", 0.0, 10.0),
        ("u_c", 1.0, "m/s", "desired surge speed", -20.0, 20.0),
        ("v_c", 0.0, "m/s", "desired sway speed", -20.0, 20.0),
    ]),
    *(Var(n, Causality.output, Variability.continuous, VarType.Real, 0.0, unit=u, depends_on=(),
          description=f"desired {n[:-2]} of the profile") for n, u in zip(_REFERENCE, _UNITS)),
    Var("t_now", Causality.local, Variability.continuous, VarType.Real, 0.0, unit="s",
        description="current communication point"),
)


class AuvReference(InterfaceSlave):
    """Sinusoidal heading profile (see module docstring)."""

    INTERFACE = INTERFACE
    MODEL_NAME = "AuvReference"

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.t_now = float(start_time)

    def _profile(self):
        a, w, t = self.amplitude, self.omega, self.t_now
        self.psi_d, self.r_d, self.rdot_d = a * math.sin(w * t), a * w * math.cos(w * t), -a * w * w * math.sin(w * t)
        self.u_d, self.udot_d, self.v_d, self.vdot_d = self.u_c, 0.0, self.v_c, 0.0

    def initialize(self):
        self._profile()

    def step(self, current_time, step_size):
        self.t_now = current_time + step_size
        self._profile()
        return True
