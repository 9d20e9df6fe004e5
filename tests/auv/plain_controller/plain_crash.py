"""A plain pythonfmu controller that fits the controller interface and kills its host process at
t = 5 s (os._exit): what a crashing native controller does to a worker. For the pool's tests only."""
import os

from pythonfmu import Fmi2Causality, Fmi2Slave, Real

INPUTS = ("psi_d", "r_d", "rdot_d", "u_d", "udot_d", "v_d", "vdot_d", "psi_m", "u_m", "v_m", "r_m")


class PlainCrash(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input, start=0.0))
        for name in ("tau_X", "tau_Y", "tau_N"):
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time >= 5.0:
            os._exit(7)
        return True
