"""A controller FMU written with nothing of auv-cosim: plain pythonfmu (Fmi2Slave only), the PD law
tau = -K_D s with s = [u - u_d, v - v_d, (r - r_d) + lambda wrap(psi - psi_d)], K_D = 5000, lambda = 0.1.
It offers the controller interface of docs/controller-interface.md and nothing else."""
import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Real

INPUTS = ("psi_d", "r_d", "rdot_d", "u_d", "udot_d", "v_d", "vdot_d", "psi_m", "u_m", "v_m", "r_m")
OUTPUTS = ("tau_X", "tau_Y", "tau_N")


class PlainPD(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input, start=0.0))
        for name in OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def _control(self):
        psi_e = (float(self.psi_m) - self.psi_d + math.pi) % (2.0 * math.pi) - math.pi
        s = (float(self.u_m) - self.u_d, float(self.v_m) - self.v_d, (float(self.r_m) - self.r_d) + 0.1 * psi_e)
        self.tau_X, self.tau_Y, self.tau_N = (-(5000.0 * x) for x in s)

    def exit_initialization_mode(self):
        self._control()        # tau at t_0 from the inputs set during initialisation

    def do_step(self, current_time, step_size):
        self._control()        # the inputs are those of the end of the step: tau for the next interval
        return True
