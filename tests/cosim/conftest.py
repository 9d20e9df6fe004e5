"""Fixtures of the core's tests: the fault relay FMU (tests/cosim/fault_fmu), built once per session."""
from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def fault_fmu(tmp_path_factory):
    """The fault relay (fault_fmu/slave.py: inputs in1..3 passed to out1..3 until ``fault_time``, then the
    ``fault`` chosen), built with plain pythonfmu."""
    from pythonfmu.builder import FmuBuilder

    return FmuBuilder.build_FMU(Path(__file__).parent / "fault_fmu" / "slave.py", dest=tmp_path_factory.mktemp("fault"))
