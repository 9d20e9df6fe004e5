"""A PID controller FMU for the AUV system: the PD baseline plus integral action,

    s = [u - u_d, v - v_d, (r - r_d) + lambda wrap(psi - psi_d)]      (the paper's measure of tracking)
    z_k = z_(k-1) + h s_k                                             (integral of s, state)
    tau = -K_D s - K_I z

Written for docs/your-controller.md; the interface it offers is docs/controller-interface.md.
"""
import math

import numpy as np

from auvcosim.fmus.interface import Causality, InterfaceSlave, Var, Variability, VarType, array_vars

P, IN, OUT, LOCAL = Causality.parameter, Causality.input, Causality.output, Causality.local
FIXED, CONT = Variability.fixed, Variability.continuous
INPUTS = (("psi_d", "rad"), ("r_d", "rad/s"), ("rdot_d", "rad/s2"), ("u_d", "m/s"), ("udot_d", "m/s2"),
          ("v_d", "m/s"), ("vdot_d", "m/s2"), ("psi_m", "rad"), ("u_m", "m/s"), ("v_m", "m/s"), ("r_m", "rad/s"))
DOF = ("surge", "sway", "yaw")

INTERFACE = (
    *array_vars("K_D", [5000.0] * 3, P, FIXED, units=("N.s/m", "N.s/m", "N.m.s"), labels=DOF, min=0.0, max=1e9,
                description="gain on s"),
    *array_vars("K_I", [500.0] * 3, P, FIXED, units=("N/m", "N/m", "N.m"), labels=DOF, min=0.0, max=1e9,
                description="gain on the integral of s"),
    Var("lam", P, FIXED, VarType.Real, 0.1, unit="1/s", min=0.0, max=10.0, description="heading gain lambda"),
    *(Var(name, IN, CONT, VarType.Real, 0.0, unit=unit) for name, unit in INPUTS),
    *(Var(name, OUT, CONT, VarType.Real, 0.0, unit=unit, depends_on=tuple(n for n, _ in INPUTS))
      for name, unit in (("tau_X", "N"), ("tau_Y", "N"), ("tau_N", "N.m"))),
    *array_vars("z", [0.0] * 3, LOCAL, CONT, units=("m", "m", "rad"), labels=DOF, description="integral of s"),
)


class PidController(InterfaceSlave):
    INTERFACE = INTERFACE

    def _s(self):
        psi_e = (self.psi_m - self.psi_d + math.pi) % (2.0 * math.pi) - math.pi
        return np.array([self.u_m - self.u_d, self.v_m - self.v_d, (self.r_m - self.r_d) + self.lam * psi_e])

    def _output(self, s, z):
        self.tau_X, self.tau_Y, self.tau_N = (float(x) for x in -(self.K_D * s) - self.K_I * z)
        self.z = z

    def initialize(self):                 # t_0: tau from the inputs set during initialisation
        self._output(self._s(), np.zeros(3))

    def step(self, current_time, step_size):   # the inputs are those of t + h: tau for [t + h, t + 2h)
        s = self._s()
        self._output(s, self.z + step_size * s)
        return True
