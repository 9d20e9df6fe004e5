"""The FMI 3.0 differences of the master (orchestrator/cosim/standards.py), on fake raw functions."""
import ctypes

from auvcosim.orchestrator.cosim import standards


def test_names_of_both_standards():
    assert standards.function_name(2, "Get", "Real") == "fmi2GetReal"
    assert standards.function_name(3, "Get", "Real") == "fmi3GetFloat64"
    assert standards.function_name(3, "Set", "Integer") == "fmi3SetInt32"
    assert standards.method_name(3, "Set", "Boolean") == "setBoolean"
    assert standards.method_name(2, "Get", "Integer") == "getInteger"


def test_fmi2_raw_calls_are_passed_through_unchanged():
    def fn(*args):
        return 0
    assert standards.raw_call(2, "Get", "Real", fn, 3) is fn
    assert standards.raw_do_step(2, fn) is fn


def test_fmi3_get_set_pass_the_number_of_values_and_convert_one_byte_booleans():
    calls = []

    def get_bool(comp, vrs, nvr, values, n_values):
        calls.append((nvr, n_values, ctypes.sizeof(values) // len(values)))
        values[0], values[1], values[2] = True, False, True
        return 0

    f = standards.raw_call(3, "Get", "Boolean", get_bool, 3)
    buf = (ctypes.c_int * 3)(7, 7, 7)             # the master's int32 buffer
    assert f("c", "vrs", 3, buf) == 0
    assert list(buf) == [1, 0, 1] and calls == [(3, 3, 1)]   # fmi3Boolean is one byte

    seen = []

    def set_bool(comp, vrs, nvr, values, n_values):
        seen.append((list(values), n_values))
        return 1

    g = standards.raw_call(3, "Set", "Boolean", set_bool, 2)
    assert g("c", "vrs", 2, (ctypes.c_int * 2)(0, 5)) == 1
    assert seen == [([False, True], 2)]

    def get_real(comp, vrs, nvr, values, n_values):
        values[0] = float(n_values)
        return 0

    out = (ctypes.c_double * 1)()
    assert standards.raw_call(3, "Get", "Real", get_real, 1)("c", "vrs", 1, out) == 0 and out[0] == 1.0


def test_fmi3_do_step_gets_its_four_output_arguments():
    seen = []

    def do_step(comp, t, h, flag, event, terminate, early, last):
        seen.append((comp, t, h, flag))
        ctypes.cast(last, ctypes.POINTER(ctypes.c_double))[0] = t + h   # writable outputs
        return 0

    step = standards.raw_do_step(3, do_step)
    assert step("c", 1.0, 0.5, 1) == 0 and seen == [("c", 1.0, 0.5, 1)]
