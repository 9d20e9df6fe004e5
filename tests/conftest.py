"""Shared fixtures: the five FMUs are built once per test session."""
import pytest


@pytest.fixture(scope="session")
def built_fmus(tmp_path_factory):
    """{name: path} of the five AUV FMUs, freshly built for this session."""
    from auvcosim.orchestrator.auv.auv_system import ensure_fmus

    return ensure_fmus(tmp_path_factory.mktemp("fmus"))
