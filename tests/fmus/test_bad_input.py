"""Bad input, everywhere: every parameter and input of every FMU, set out of range, NaN and +inf through fmpy.

Table-driven from each FMU's ``INTERFACE`` (the declaration in ``fmus/<name>/slave.py``), cross-checked
against the built modelDescription. For each bad value the FMU must (fmus/README.md, "Errors"):

* log, with status fmi2Error, one message naming the variable, the value and the allowed range;
* keep the old value, and refuse the next ``fmi2DoStep`` with discard (fmpy raises
  ``FMICallException`` with status 2), naming the variable again;
* recover once a valid value is set again (the next step is ok).

One instance per FMU is reused for all its variables (a valid value is restored after each case), plus
one check per FMU that a bad value given in initialisation mode -- the way a host normally sets
parameters -- makes the first step discard. Boolean variables have no bad value through the FMI API
(every fmi2Boolean is true or false) and String variables are not used by these FMUs: neither is in the table.
"""
from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

from auvcosim.fmus.build import discover
from auvcosim.fmus.interface import Causality, VarType

FMI_ERROR, FMI_DISCARD = 3, 2
INT32 = (-2 ** 31, 2 ** 31 - 1)


def _interfaces() -> dict:
    """{fmu folder name: INTERFACE} imported from each fmus/<name>/slave.py."""
    out = {}
    for folder in discover():
        spec = importlib.util.spec_from_file_location(f"_bad_input_{folder.name}_slave", folder / "slave.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        out[folder.name] = module.INTERFACE
    return out


INTERFACES = _interfaces()


def _fmt_range(var) -> str:
    lo = "-inf" if var.min is None else repr(var.min)
    hi = "inf" if var.max is None else repr(var.max)
    return f"[{lo}, {hi}]"


def bad_values(var) -> list:
    """The bad values of one variable: below min / above max where declared; NaN and +inf for Reals."""
    values = []
    if var.type == VarType.Real:
        if var.min is not None:
            values.append(float(var.min) - max(1.0, abs(float(var.min))))
        if var.max is not None:
            values.append(float(var.max) + max(1.0, abs(float(var.max))))
        values += [math.nan, math.inf]
    elif var.type == VarType.Integer:   # only values an fmi2Integer (int32) can carry
        if var.min is not None and int(var.min) > INT32[0]:
            values.append(int(var.min) - 1)
        if var.max is not None and int(var.max) < INT32[1]:
            values.append(int(var.max) + 1)
    return values


CASES = [(fmu, var) for fmu, iface in INTERFACES.items() for var in iface
         if var.causality in (Causality.parameter, Causality.input) and bad_values(var)]


def test_the_table_covers_every_fmu_and_is_not_trivial():
    assert set(INTERFACES) == {"plant", "sensors", "observer", "guidance", "controller", "reference",
                               "plant6", "sensors6", "observer6", "guidance6", "controller6"}
    per_fmu = {fmu: sum(1 for f, _ in CASES if f == fmu) for fmu in INTERFACES}
    assert all(n >= 4 for n in per_fmu.values()), per_fmu   # the reference FMU has 4 parameters
    n_values = sum(len(bad_values(v)) for _, v in CASES)
    print(f"\nbad-input table: {len(CASES)} variables, {n_values} bad values; per FMU {per_fmu}")
    assert n_values >= 3 * len(CASES) // 2


class LoggedInstance:
    """An fmpy FMU2Slave with loggingOn=True whose logger keeps every (status, message)."""

    def __init__(self, unzip_dir: Path, md, name: str):
        self.messages: list[tuple[int, str]] = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._log)
        cb.allocateMemory = defaultCallbacks.allocateMemory
        cb.freeMemory = defaultCallbacks.freeMemory
        self._cb = cb
        self.vars = {v.name: v for v in md.modelVariables}
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip_dir),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=cb, loggingOn=True)
        self.t = 0.0

    def _log(self, env, instance, status, category, message):
        self.messages.append((status, message.decode("utf-8", "replace").replace("%%", "%")))

    def start(self, **values):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set(values)
        self.fmu.exitInitializationMode()

    def set(self, values: dict):
        for name, value in values.items():
            v = self.vars[name]
            {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger,
             "Boolean": self.fmu.setBoolean}[v.type]([v.valueReference], [value])

    def get(self, name):
        v = self.vars[name]
        return {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                "Boolean": self.fmu.getBoolean}[v.type]([v.valueReference])[0]

    def step(self) -> int:
        """One doStep of 0.5 s; returns the FMI status (0 ok, 2 discard), advancing time only on ok."""
        try:
            self.fmu.doStep(currentCommunicationPoint=self.t, communicationStepSize=0.5)
        except FMICallException as exc:
            return exc.status
        self.t += 0.5
        return 0

    def take(self) -> list[tuple[int, str]]:
        out, self.messages = self.messages, []
        return out

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture(scope="module")
def instances(fmu_dirs):
    """One running instance per FMU (default start values), reused by every case of that FMU."""
    from fmpy import read_model_description

    made = {}
    for fmu, unzip in fmu_dirs.items():
        inst = LoggedInstance(unzip, read_model_description(str(unzip)), f"bad_{fmu}")
        inst.start()
        assert inst.step() == 0, inst.messages
        inst.take()
        made[fmu] = inst
    yield made
    for inst in made.values():
        inst.free()


def test_model_descriptions_declare_the_interface_ranges(fmu_dirs):
    """The table comes from INTERFACE; the modelDescription the host sees must carry the same ranges."""
    from fmpy import read_model_description

    wrong = []
    for fmu, iface in INTERFACES.items():
        md_vars = {v.name: v for v in read_model_description(str(fmu_dirs[fmu])).modelVariables}
        for var in iface:
            mv = md_vars[var.name]
            for attr in ("min", "max"):
                want = getattr(var, attr)
                got = getattr(mv, attr)
                if (want is None) != (got is None) or (want is not None and float(got) != float(want)):
                    wrong.append(f"{fmu}.{var.name}: {attr} {got!r} in modelDescription, {want!r} in INTERFACE")
    assert wrong == []


@pytest.mark.parametrize("fmu,var", CASES, ids=[f"{f}.{v.name}" for f, v in CASES])
def test_bad_value_is_rejected_with_a_message_and_the_step_discards(instances, fmu, var):
    inst = instances[fmu]
    good = inst.get(var.name)
    for value in bad_values(var):
        inst.set({var.name: value})
        msgs = inst.take()
        errors = [m for s, m in msgs if s == FMI_ERROR]
        assert len(errors) == 1, (value, msgs)
        msg = errors[0]
        shown = repr(float(value)) if var.type == VarType.Real else repr(int(value))
        assert f"fmi2Set{var.type.value}: {var.name} = {shown}" in msg, msg    # variable and value
        assert _fmt_range(var) in msg, msg                                     # the allowed range
        assert "value rejected" in msg, msg
        assert inst.get(var.name) == good            # the old value is kept
        assert inst.step() == FMI_DISCARD, f"{fmu}.{var.name} = {value!r} did not make doStep discard"
        refused = [m for s, m in inst.take() if s == FMI_ERROR]
        assert any("fmi2DoStep" in m and "refused" in m and var.name in m and shown in m for m in refused), refused
        inst.set({var.name: good})                   # a valid value clears the problem
        assert [m for s, m in inst.take() if s == FMI_ERROR] == []
    assert inst.step() == 0, inst.take()


@pytest.mark.parametrize("fmu", sorted(INTERFACES))
def test_bad_parameter_in_initialisation_mode_discards_the_first_step(fmu_dirs, fmu):
    """The usual way: parameters set between enter- and exitInitializationMode. Every bad value of
    every parameter of the FMU is given at once; the first doStep is refused and names each of them."""
    from fmpy import read_model_description

    params = [v for f, v in CASES if f == fmu and v.causality == Causality.parameter]
    assert params
    inst = LoggedInstance(fmu_dirs[fmu], read_model_description(str(fmu_dirs[fmu])), f"init_{fmu}")
    try:
        bad = {v.name: bad_values(v)[-1] for v in params}   # +inf for Reals, max + 1 (or min - 1) for Integers
        inst.start(**bad)
        set_errors = [m for s, m in inst.take() if s == FMI_ERROR]
        assert len(set_errors) == len(bad)
        assert inst.step() == FMI_DISCARD
        refused = "\n".join(m for s, m in inst.take() if s == FMI_ERROR)
        missing = [n for n in bad if f"{n} = " not in refused]
        assert missing == [], f"doStep did not name {missing}"
    finally:
        inst.free()
