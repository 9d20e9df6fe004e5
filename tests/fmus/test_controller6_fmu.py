"""The 6-DOF controller FMU (fmus/controller6) through FMI: a pitch at the Euler-angle singularity is refused
with a message naming theta and the allowed range; as for every exception in a step (fmus/README.md,
"Errors") this and every later step is discarded, and the instance stays alive and is freed normally."""
import math

import pytest
from fmpy.fmi1 import FMICallException


def test_singular_pitch_is_a_discard_naming_theta_and_the_limit(fmu_dirs, fmi_instance):
    inst = fmi_instance(fmu_dirs["controller6"], theta_m=0.1, u_m=1.0, **{"rate_d_surge": 1.0})
    inst.step()
    tau = inst.get("tau_X")[0]
    assert math.isfinite(tau)
    inst.set(theta_m=math.radians(89.9))
    with pytest.raises(FMICallException) as exc:
        inst.step()
    assert exc.value.status == 2                                                    # fmi2Discard
    assert any("theta" in m and "(-89, 89) deg" in m for _, m in inst.messages)
    with pytest.raises(FMICallException):
        inst.step()                                                                 # still discarded
    assert math.isfinite(inst.get("tau_X")[0])                                      # last valid output kept
