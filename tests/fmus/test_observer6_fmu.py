"""The 6-DOF observer FMU (fmus/observer6) through FMI: a tilted, turning attitude takes the general 3-D path of
models.observers, bit for bit; the FMU state save/restore continues the estimate bit for bit."""
import math

import numpy as np

from auvcosim.models import observers as ob

INPUTS = ("x_m", "y_m", "z_m", "phi_m", "theta_m", "psi_m", "p_m", "q_m", "r_m", "ax_m", "ay_m", "az_m")


def _row(k):
    t = 0.5 * k
    return dict(x_m=t, y_m=0.2 * t, z_m=5.0 + 0.1 * t, phi_m=0.1 * math.sin(0.1 * t), theta_m=-0.05, psi_m=0.02 * t,
                p_m=0.01 * math.cos(0.1 * t), q_m=0.0, r_m=0.02, ax_m=0.01, ay_m=0.02, az_m=-9.8)


def test_3d_estimate_is_the_model_and_restores_bit_for_bit(fmu_dirs, fmi_instance):
    inst = fmi_instance(fmu_dirs["observer6"], u_hat0=1.0, z_hat0=5.0, **_row(0))
    gains = ob.ObserverGains()
    st = ob.observer_initial_state((1.0, 0.0, 0.0), (0.0, 0.0, 5.0))
    held = _row(0)
    got, want = [], []
    for k in range(30):
        inst.set(**_row(k))
        inst.step()
        x, y, z, phi, th, psi, p, q, r, ax, ay, az = (float(held[n]) for n in INPUTS)
        a_c = ob.acceleration_correction((phi, th, psi), (p, q, r), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 9.81)
        st = ob.observer_step(st, (x, y, z), (phi, th, psi), (p, q, r), (ax, ay, az), a_c, 0.5, gains)
        held = _row(k)
        got.append(inst.get(*ob.OBSERVER_STATE_NAMES))
        want.append(st.tolist())
    assert got == want and abs(got[-1][2]) > 0.0                                # heave estimate moves
    saved = inst.fmu.getFMUstate()
    first = []
    for k in range(30, 40):
        inst.set(**_row(k))
        inst.step()
        first.append(inst.get(*ob.OBSERVER_STATE_NAMES))
    inst.fmu.setFMUstate(saved)
    inst.t = 15.0
    again = []
    for k in range(30, 40):
        inst.set(**_row(k))
        inst.step()
        again.append(inst.get(*ob.OBSERVER_STATE_NAMES))
    assert again == first
    assert np.isfinite(np.array(first)).all()
