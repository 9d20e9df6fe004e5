"""Fault-injection FMU for the master's tests: a 3-channel relay out[i] = in[i] that fails on purpose.

fault: 0 none; 1 doStep returns discard; 2 an exception escapes doStep (pythonfmu turns it into
fmi2Fatal); 3 the outputs become NaN; 4 doStep sleeps ``hang_seconds`` (a hang); 5 the process that
runs the FMU aborts (a crash in native code: SIGABRT).
The fault starts at the first doStep whose end time reaches ``fault_time``. It subclasses pythonfmu's
Fmi2Slave directly (not InterfaceSlave) so that faults 2 and 3 are not intercepted.
"""
import math
import os
import time

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class FaultRelay(Fmi2Slave):
    """Relay with an injectable fault."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fault = 0
        self.fault_time = 1.0
        self.hang_seconds = 5.0
        self.injected = False
        for i in (1, 2, 3):
            setattr(self, f"in{i}", 0.0)
            setattr(self, f"out{i}", 0.0)
            self.register_variable(Real(f"in{i}", causality=Fmi2Causality.input))
        for i in (1, 2, 3):
            self.register_variable(Real(f"out{i}", causality=Fmi2Causality.output))
        self.register_variable(Integer("fault", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("fault_time", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("hang_seconds", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Boolean("injected", causality=Fmi2Causality.output))

    def exit_initialization_mode(self):
        for i in (1, 2, 3):
            setattr(self, f"out{i}", getattr(self, f"in{i}"))

    def do_step(self, current_time, step_size):
        end = current_time + step_size
        if self.fault and end >= self.fault_time - 1e-9:
            self.injected = True
            if self.fault == 1:
                self.log("fault injected: discard", )
                return False
            if self.fault == 2:
                raise RuntimeError(f"fault injected: exception at t = {end}")
            if self.fault == 4:
                time.sleep(self.hang_seconds)
            if self.fault == 5:
                os.abort()
        for i in (1, 2, 3):
            setattr(self, f"out{i}", math.nan if (self.fault == 3 and self.injected) else getattr(self, f"in{i}"))
        return True
