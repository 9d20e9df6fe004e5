"""Scenario builds: start overrides replace declared starts in modelDescription.xml and in the slave,
are checked like host-set values, enter the source hash, and leave the default build untouched."""
import zipfile

import pytest

from auvcosim.fmus.build import FMUS_ROOT, BuildError, build_fmu, read_build_record, source_hash
from auvcosim.fmus.interface import START_OVERRIDES, InterfaceError, with_starts

PLANT = FMUS_ROOT / "plant"


def _plant_interface():
    import importlib.util

    spec = importlib.util.spec_from_file_location("plant_slave_for_test", PLANT / "slave.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.INTERFACE


def test_with_starts_replaces_only_named_parameters_and_converts_to_their_type():
    iface = _plant_interface()
    new = with_starts(iface, {"u0": 1, "parameter_set": 1})
    by = {v.name: v for v in new}
    assert by["u0"].start == 1.0 and type(by["u0"].start) is float and by["parameter_set"].start == 1
    assert [v for v in new if v.name not in ("u0", "parameter_set")] == \
        [v for v in iface if v.name not in ("u0", "parameter_set")]


def test_bad_start_overrides_are_all_reported():
    with pytest.raises(InterfaceError) as info:
        with_starts(_plant_interface(), {"nope": 1.0, "tau_X": 5.0, "u0": 99.0, "max_step": float("nan")})
    text = str(info.value)
    assert len(info.value.problems) == 4
    for needle in ("'nope': no such variable", "'tau_X': input", "u0 = 99.0 m/s is outside the allowed range",
                   "max_step = nan"):
        assert needle in text, needle
    with pytest.raises(BuildError, match="outside the allowed range"):
        build_fmu(PLANT, "/nonexistent-never-written", starts={"u0": 99.0})


def test_a_scenario_build_is_reproducible_and_never_the_default_build(tmp_path):
    assert source_hash(PLANT) == source_hash(PLANT, starts=None) == source_hash(PLANT, starts={})
    starts = {"u0": 1.5, "psi0": 0.25}
    assert source_hash(PLANT, starts=starts) != source_hash(PLANT)
    a = build_fmu(PLANT, tmp_path / "a", starts=starts, scenario="s")
    b = build_fmu(PLANT, tmp_path / "b", starts=dict(reversed(list(starts.items()))), scenario="s")
    assert a.read_bytes() == b.read_bytes()
    record = read_build_record(a)
    assert record["scenario"] == "s" and record["start_overrides"] == ["psi0", "u0"]
    with zipfile.ZipFile(a) as zf:
        assert f"resources/{START_OVERRIDES}" in zf.namelist()
    from fmpy import read_model_description

    starts_xml = {v.name: v.start for v in read_model_description(str(a)).modelVariables}
    assert (starts_xml["u0"], starts_xml["psi0"], starts_xml["v0"]) == ("1.5", "0.25", "0.0")
