"""The five 6-DOF FMUs (fmus/plant6, sensors6, observer6, guidance6, controller6): validation, the
noise generators in the FMU state, the Healey & Lienard swap-in, bad parameters, the README tables,
the C host, and the cross-check references (fmpy and libcosim give the models' bits). (Bad inputs of every
variable: tests/fmus/test_bad_input.py; byte-reproducible builds: test_fmus.py; the 6-DOF system
against the in-process loop: tests/auv/test_cosim6.py.)"""
import functools

import fmpy
import numpy as np
import pytest
from fmpy.util import read_csv, read_ref_opt_file
from fmpy.validation import validate_fmu

from auvcosim.fmus import references6 as refs6
from auvcosim.fmus.references import FMUS_ROOT, Table

from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6
from auvcosim.models.integration import IntegratorConfig, integrate_step
from auvcosim.models.npsauv6 import HL_PLANT, hl_nu_dot, hl_rhs

FOLDERS6 = ("plant6", "sensors6", "observer6", "guidance6", "controller6")


@pytest.mark.parametrize("folder", FOLDERS6)
def test_validate_fmu_finds_no_problem(built_fmus, folder):
    assert validate_fmu(str(built_fmus[folder])) == []


def test_sensors6_state_with_both_generators_restores_bit_for_bit(fmu_dirs, fmi_instance):
    inst = fmi_instance(fmu_dirs["sensors6"], seed=5, bound_x=1.0, bound_z=0.2)
    truth = dict(zip(s6.TRUTH6_NAMES, np.linspace(0.1, 1.8, 18)))
    for _ in range(10):
        inst.set(**truth)
        inst.step()
    saved = inst.fmu.getFMUstate()
    blob = inst.fmu.serializeFMUstate(saved)
    first = []
    for _ in range(20):
        inst.set(**truth)
        inst.step()
        first.append(inst.get(*s6.MEASUREMENT6_NAMES))
    inst.fmu.setFMUstate(saved)
    inst.t = 5.0
    again = []
    for _ in range(20):
        inst.set(**truth)
        inst.step()
        again.append(inst.get(*s6.MEASUREMENT6_NAMES))
    assert first == again and len(set(map(tuple, first))) == 20            # fresh noise every sample
    other = fmi_instance(fmu_dirs["sensors6"], "fresh", seed=99)
    other.fmu.setFMUstate(other.fmu.deSerializeFMUstate(blob))
    other.t = 5.0
    third = []
    for _ in range(20):
        other.set(**truth)
        other.step()
        third.append(other.get(*s6.MEASUREMENT6_NAMES))
    assert third == first
    # the model: the same 30 samples from the same seed (planar channels also the 3-DOF block's)
    cfg = s6.Sensor6Config(planar=sn.PAPER_NOISE.with_values(seed=5, bound_x=1.0), bound_z=0.2)
    st = s6.sensor6_initial_state(cfg)
    tr = np.array(list(truth.values()))
    st, _ = s6.sensor6_step(st, np.zeros(18), 0.0, cfg)
    for k in range(1, 31):
        st, m = s6.sensor6_step(st, tr, 0.5 * k, cfg)
    assert m.tolist() == first[-1]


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


@pytest.mark.parametrize("folder", FOLDERS6)
def test_readme_interface_table_is_the_declaration(folder):
    from auvcosim.fmus.interface import interface_table
    from auvcosim.fmus.references import INTERFACE_BEGIN, INTERFACE_END, load_interface

    text = (FMUS_ROOT / folder / "README.md").read_text()
    block = text[text.index(INTERFACE_BEGIN) + len(INTERFACE_BEGIN):text.index(INTERFACE_END)]
    assert block == "\n" + interface_table(load_interface(folder))


_C_HOST_CASES6 = {  # folder: (input, value, output, steps)
    "plant6": ("tau_Z", 400.0, "w", 6),
    "sensors6": ("w", 1.5, "w_m", 6),
    "observer6": ("z_m", 10.0, "z_hat", 6),
    "guidance6": ("y_m", 30.0, "pos_d_yaw", 6),
    "controller6": ("rate_d_surge", 1.0, "tau_X", 6),
}


def test_c_host_runs_each_6dof_fmu_twice_and_exits_cleanly(c_host, fmu_dirs):
    procs = {}
    for folder, (inp, value, out, steps) in _C_HOST_CASES6.items():
        var = {v.name: v for v in fmpy.read_model_description(str(fmu_dirs[folder])).modelVariables}
        procs[folder] = c_host.run(fmu_dirs[folder], var[inp].valueReference, value, var[out].valueReference, steps)
    for folder, (inp, value, out, steps) in _C_HOST_CASES6.items():
        values = c_host.values(procs[folder])
        ref = fmpy.simulate_fmu(str(fmu_dirs[folder]), start_values={inp: value}, stop_time=0.5 * steps,
                                output_interval=0.5)[out][-1]
        assert ref != 0.0, folder
        assert values == [ref, ref], folder


# -- cross-check references (fmus/references6.py) -----------------------------------------------------------

DEFAULT6 = {s.folder: s for s in refs6.REFERENCE_SETS6 if not s.variant}


@functools.lru_cache(maxsize=None)
def _expected6(ref):
    """The reference computed now from the models, with the committed inputs."""
    return refs6.reference_outputs6(ref, Table.from_csv((FMUS_ROOT / ref.folder / ref.in_file).read_text()))


def test_committed_6dof_references_are_current():
    assert refs6.check_references6() == []
    assert {r.folder for r in refs6.REFERENCE_SETS6} == set(FOLDERS6)


@pytest.mark.parametrize("ref", refs6.REFERENCE_SETS6, ids=lambda r: r.name)
def test_fmpy_simulate_fmu_reproduces_the_6dof_reference(fmu_dirs, ref):
    """fmpy.simulate_fmu with the committed _in.csv and _ref.opt gives the models' outputs bit for bit."""
    opts = read_ref_opt_file(str(FMUS_ROOT / ref.folder / ref.opt_file))
    res = fmpy.simulate_fmu(str(fmu_dirs[ref.folder]), start_time=opts["StartTime"], stop_time=opts["StopTime"],
                            output_interval=opts["StepSize"], relative_tolerance=opts["RelTol"],
                            input=read_csv(str(FMUS_ROOT / ref.folder / ref.in_file)), start_values=ref.start())
    exp = _expected6(ref)
    got = np.column_stack([np.asarray(res[n], dtype=float) for n in exp.names])
    assert got.tobytes() == exp.values.tobytes(), ref.name
    assert np.ptp(exp.values[:, 1:], axis=0).max() > 0.0                          # the outputs move


@pytest.mark.parametrize("folder", FOLDERS6)
def test_libcosimpy_gives_the_6dof_reference(built_fmus, folder):
    """libcosim steps the FMU alone, inputs of t_k through an override manipulator: the same bits."""
    cosim = pytest.importorskip("libcosimpy.CosimExecution")
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    ref = DEFAULT6[folder]
    inputs = Table.from_csv((FMUS_ROOT / folder / ref.in_file).read_text())
    exp = _expected6(ref)
    var = {v.name: v for v in fmpy.read_model_description(str(built_fmus[folder])).modelVariables}
    log_output_level(CosimLogLevel.ERROR)
    ex = cosim.CosimExecution.from_step_size(step_size=int(0.5e9))
    idx = ex.add_local_slave(local_slave=CosimLocalSlave(fmu_path=str(built_fmus[folder]), instance_name=folder))
    obs = CosimObserver.create_last_value()
    ex.add_observer(observer=obs)
    override = CosimManipulator.create_override()
    ex.add_manipulator(manipulator=override)
    names = inputs.names[1:]
    for n, v in zip(names, inputs.values[0, 1:]):
        assert ex.real_initial_value(slave_index=idx, variable_reference=var[n].valueReference, value=float(v))
    getters = {"Real": obs.last_real_values, "Integer": obs.last_integer_values, "Boolean": obs.last_boolean_values}
    got = []
    for k in range(len(inputs.values) - 1):
        assert override.slave_real_values(idx, [var[n].valueReference for n in names],
                                          [float(v) for v in inputs.values[k, 1:]])
        assert ex.step(step_count=1)
        got.append([float(getters[var[n].type](slave_index=idx, variable_references=[var[n].valueReference])[0])
                    for n in exp.names[1:]])
    assert np.array(got).tobytes() == exp.values[1:, 1:].tobytes(), folder
