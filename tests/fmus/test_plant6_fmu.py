"""The 6-DOF plant FMU (fmus/plant6) through FMI: the Healey & Lienard swap-in is the model, bit for bit; the
true vehicle with an embedding set is refused with a message."""
import numpy as np
import pytest

from auvcosim.models import sensors6 as s6
from auvcosim.models.integration import IntegratorConfig, integrate_step
from auvcosim.models.npsauv6 import HL_PLANT, hl_nu_dot, hl_rhs


def test_plant6_healey_lienard_swap_in_is_the_model(fmu_dirs, fmi_instance):
    inst = fmi_instance(fmu_dirs["plant6"], plant=1, u0=1.0, z0=5.0, max_step=0.05)
    tau = np.array([120.0, 300.0, -200.0, 40.0, -500.0, 800.0])
    x = np.zeros(12)
    x[6], x[2] = 1.0, 5.0
    cfg = IntegratorConfig(max_step=0.05)
    for k in range(40):
        inst.set(**{f"tau_{n}": v for n, v in zip("XYZKMN", tau)})
        inst.step()
        x = integrate_step(hl_rhs, 0.5 * k, x, 0.5, tau, HL_PLANT, cfg)
    assert inst.get(*s6.TRUTH6_NAMES[:12]) == x.tolist()
    assert inst.get(*s6.TRUTH6_NAMES[12:]) == hl_nu_dot(x[:6], x[6:], tau, HL_PLANT).tolist()


def test_plant6_true_vehicle_with_an_embedding_set_is_refused(fmu_dirs, fmi_instance):
    from fmpy.fmi1 import FMICallException

    inst = fmi_instance(fmu_dirs["plant6"], parameter_set=1, plant=1)
    with pytest.raises(FMICallException):
        inst.step()
    assert any("healey_lienard" in m and "npsauv_6dof" in m for _, m in inst.messages)
