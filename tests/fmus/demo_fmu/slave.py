"""Demo FMU used only by tests/fmus/test_infrastructure.py: a first-order lag and an integrator.

Continuous model, input u held constant over each step (zero-order hold):
    x1' = (K g u - x1) / T        (lag; g = demo_helpers.GAIN, a constant of an embedded module)
    x2' = u                       (integral of u)
Discretisation: the exact ZOH map, applied n_sub times with h/n_sub (mathematically the same map, so the
result is independent of n_sub up to rounding):
    a = exp(-h / (n_sub T)),  x1 <- a x1 + (1 - a) K g u_k,  x2 <- x2 + (h / n_sub) u_k.
Outputs: y = x1 holds at t_k (no feedthrough); e = u - y is direct feedthrough of u; steps counts steps.
enabled = false freezes x (steps still counts).
"""
import numpy as np

from auvcosim.fmus.interface import Causality, Initial, InterfaceSlave, Var, Variability, VarType
from demo_helpers import GAIN

INTERFACE = (
    Var("T", Causality.parameter, Variability.fixed, VarType.Real, 2.0, unit="s",
        description="time constant of the lag", min=0.1, max=100.0),
    Var("K", Causality.parameter, Variability.tunable, VarType.Real, 1.0,
        description="gain of the lag (times demo_helpers.GAIN)", min=-10.0, max=10.0),
    Var("n_sub", Causality.parameter, Variability.fixed, VarType.Integer, 1,
        description="exact sub-steps per communication step", min=1, max=100),
    Var("enabled", Causality.parameter, Variability.tunable, VarType.Boolean, True,
        description="false freezes the state"),
    Var("u", Causality.input, Variability.continuous, VarType.Real, 0.0, unit="m",
        description="input, held over the step"),
    Var("y", Causality.output, Variability.continuous, VarType.Real, 0.0, unit="m", depends_on=(),
        description="lag output x[1] at t_k"),
    Var("e", Causality.output, Variability.continuous, VarType.Real, 0.0, unit="m", depends_on=("u",),
        description="u - y (direct feedthrough)"),
    Var("steps", Causality.output, Variability.discrete, VarType.Integer, 0, depends_on=(),
        description="completed communication steps"),
    Var("x[1]", Causality.local, Variability.continuous, VarType.Real, 0.0, unit="m",
        initial=Initial.exact, description="state: lag"),
    Var("x[2]", Causality.local, Variability.continuous, VarType.Real, 0.0, unit="m.s",
        initial=Initial.exact, description="state: integral of u"),
)


class DemoLag(InterfaceSlave):
    """First-order lag + integrator (see module docstring)."""

    INTERFACE = INTERFACE

    @property
    def y(self) -> float:
        return float(self.x[0])

    @property
    def e(self) -> float:
        return self.u - self.y

    def step(self, current_time, step_size):
        if not self.enabled:
            self.steps += 1
            return True
        hs = step_size / self.n_sub
        a = np.exp(-hs / self.T)
        x = self.x.copy()
        for _ in range(self.n_sub):
            x[0] = a * x[0] + (1.0 - a) * self.K * GAIN * self.u
            x[1] = x[1] + hs * self.u
        self.x = x
        self.steps += 1
        return True
