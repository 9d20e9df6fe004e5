"""The plant FMU's own behaviour through FMI: its Integer selectors are the code tables of models/, and its
FMU state.

``parameter_set`` = k selects ``PARAMETER_SET_NAMES[k]`` and ``integration_method`` = k selects
``METHOD_CODES[k]`` (models/params.py, models/integration.py): one step of the FMU equals one
``integrate_step`` of the model with that choice, bit for bit, and different codes give different motion.
A saved FMU state (the vehicle state and the parameters) continues bit for bit, also in a fresh instance.
Checks common to all FMUs (validation, references, hosts, bad values) are in test_all_fmus.py.
"""
from __future__ import annotations

import numpy as np
import pytest

from auvcosim.models.integration import METHOD_CODES, IntegratorConfig, integrate_step
from auvcosim.models.params import PARAMETER_SET_NAMES, parameter_set
from auvcosim.models.plant import vehicle_rhs
from fmu_helpers import check_state_restore, set_id, sets_of

STATE = ("x", "y", "psi", "u", "v", "r")
START = {"psi0": 0.3, "u0": 1.2, "v0": 0.1, "r0": 0.02}
TAU = (300.0, -200.0, 150.0)


def fmu_step(fmu_dirs, fmi_instance, **codes) -> np.ndarray:
    inst = fmi_instance(fmu_dirs["plant"], **START, **codes)
    inst.set(tau_X=TAU[0], tau_Y=TAU[1], tau_N=TAU[2])
    inst.step(0.5)
    return np.array(inst.get(*STATE), dtype=float)


def model_step(name: str, method) -> np.ndarray:
    x0 = np.array([0.0, 0.0, START["psi0"], START["u0"], START["v0"], START["r0"]])
    return integrate_step(vehicle_rhs, 0.0, x0, 0.5, np.array(TAU), parameter_set(name),
                          IntegratorConfig(method=method))


@pytest.mark.parametrize("code", range(len(PARAMETER_SET_NAMES)))
def test_parameter_set_code_selects_the_named_set(fmu_dirs, fmi_instance, code):
    got = fmu_step(fmu_dirs, fmi_instance, parameter_set=code)
    assert got.tobytes() == model_step(PARAMETER_SET_NAMES[code], METHOD_CODES[0]).tobytes()


@pytest.mark.parametrize("code", range(len(METHOD_CODES)))
def test_integration_method_code_selects_the_method(fmu_dirs, fmi_instance, code):
    got = fmu_step(fmu_dirs, fmi_instance, integration_method=code)
    assert got.tobytes() == model_step(PARAMETER_SET_NAMES[0], METHOD_CODES[code]).tobytes()


def test_the_codes_matter(fmu_dirs, fmi_instance):
    runs = [fmu_step(fmu_dirs, fmi_instance, parameter_set=k) for k in range(len(PARAMETER_SET_NAMES))]
    assert len({r.tobytes() for r in runs}) == len(runs)     # each parameter set moves the vehicle differently


@pytest.mark.parametrize("ref", sets_of("plant"), ids=set_id)
def test_fmu_state_restore_continues_bit_identically(fmu_dirs, fmi_instance, ref):
    check_state_restore(fmu_dirs, fmi_instance, ref)
