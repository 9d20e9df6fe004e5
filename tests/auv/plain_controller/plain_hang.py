"""A plain pythonfmu controller that fits the controller interface and hangs in fmi2DoStep from t = 2 s
(it sleeps for an hour): a controller stuck in native code, for the --step-timeout tests only."""
import time

from pythonfmu import Fmi2Causality, Fmi2Slave, Real

INPUTS = ("psi_d", "r_d", "rdot_d", "u_d", "udot_d", "v_d", "vdot_d", "psi_m", "u_m", "v_m", "r_m")


class PlainHang(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input, start=0.0))
        for name in ("tau_X", "tau_Y", "tau_N"):
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        if current_time >= 2.0:
            time.sleep(3600.0)
        return True
