"""Shared fixtures: the five FMUs are built once per test session."""
import pytest


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    """{name: path} of the five AUV FMUs, freshly built for this session."""
    from auvcosim.orchestrator.auv.auv_system import ensure_fmus

    return ensure_fmus(tmp_path_factory.mktemp("fmus"))


@pytest.fixture(scope="session")
def built_fmus3(tmp_path_factory):
    """{name: path} of the FMI 3.0 builds of every FMU folder, freshly built for this session."""
    from auvcosim.fmus.build import build_all

    return {p.stem: p for p in build_all(tmp_path_factory.mktemp("fmus3"), fmi=3)}
