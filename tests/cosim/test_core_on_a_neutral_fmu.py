"""The generic core on a neutral FMU: two first-order lags (tests/fmus/demo_fmu), no AUV block.

The demo lag is an exact zero-order-hold map, x_{k+1} = a x_k + (1 - a) K g u_k with a = exp(-h/T), and
its output y = x has no direct feedthrough. So what the master feeds each FMU can be checked exactly:
under Gauss-Seidel the downstream lag steps on the upstream output at t_{k+1}, under Jacobi at t_k.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from auvcosim.fmus.build import build_fmu
from auvcosim.orchestrator.cosim.errors import ConfigurationError, DivergenceError
from auvcosim.orchestrator.cosim.fmi import wrap_functions
from auvcosim.orchestrator.cosim.interface import causal_order, check_system, read_interface
from auvcosim.orchestrator.cosim.master import CoSimulation
from auvcosim.orchestrator.cosim.system import (
    Algorithm,
    Component,
    Connection,
    Experiment,
    RunStatus,
    System,
)

DEMO = Path(__file__).resolve().parents[1] / "fmus" / "demo_fmu"
T, H = 2.0, 0.5


@pytest.fixture(scope="module")
def lag(tmp_path_factory) -> str:
    return str(build_fmu(DEMO, tmp_path_factory.mktemp("neutral")))


def chain(lag: str) -> System:
    """a (u = 1 held) -> b: a.y feeds b.u."""
    return System((Component("a", lag, {"T": T, "u": 1.0}), Component("b", lag, {"T": T})),
                  (Connection(("a", "y"), ("b", "u")),))


def expected_downstream(a_y: np.ndarray, gauss_seidel: bool) -> np.ndarray:
    """b.y from the recorded a.y by the exact lag map (K g read off a's first step)."""
    alpha = math.exp(-H / T)
    kg = a_y[1] / (1.0 - alpha)       # a starts at rest with u = 1: a.y_1 = (1 - alpha) K g
    b = np.zeros_like(a_y)
    for k in range(len(a_y) - 1):
        u = a_y[k + 1] if gauss_seidel else a_y[k]
        b[k + 1] = alpha * b[k] + (1.0 - alpha) * kg * u
    return b


@pytest.mark.parametrize("algorithm", [Algorithm.GAUSS_SEIDEL, Algorithm.JACOBI])
def test_each_algorithm_feeds_the_downstream_fmu_the_output_it_promises(lag, algorithm):
    res = CoSimulation(chain(lag)).run(Experiment(stop_time=10.0, step_size=H, algorithm=algorithm))
    assert res.status is RunStatus.OK and res.status == "ok" and f"{res.status}" == "ok"
    assert res.order == ["a", "b"]
    want = expected_downstream(res["a.y"], algorithm is Algorithm.GAUSS_SEIDEL)
    np.testing.assert_allclose(res["b.y"], want, rtol=1e-12, atol=1e-15)
    # and not the other algorithm's feed (one step h of delay apart)
    other = expected_downstream(res["a.y"], algorithm is not Algorithm.GAUSS_SEIDEL)
    assert np.max(np.abs(res["b.y"] - other)) > 1e-3
    assert res["b.steps"][-1] == res["a.steps"][-1] == 20


def test_the_default_record_is_every_output_of_every_instance_in_order(lag):
    res = CoSimulation(chain(lag)).run(Experiment(stop_time=1.0, step_size=H))
    assert res.names == ["a.y", "a.e", "a.steps", "b.y", "b.e", "b.steps"]
    assert res.values.shape == (3, 6) and list(res.time) == [0.0, 0.5, 1.0]


def test_a_bound_stops_the_run_with_the_variable_and_the_bound_and_keeps_the_rows(lag):
    exp = Experiment(stop_time=10.0, step_size=H, record=(("a", "y"), ("b", "y")), bounds={("b", "y"): 0.5})
    res = CoSimulation(chain(lag)).run(exp)
    assert res.status is RunStatus.DIVERGED
    err = res.error
    assert isinstance(err, DivergenceError)
    assert (err.instance, err.variable, err.bound) == ("b", "y", 0.5)
    assert abs(res["b.y"][-1]) > 0.5 and np.all(np.abs(res["b.y"][:-1]) <= 0.5)
    assert err.time == res.time[-1]


def test_on_slave_sees_every_call_and_wrapping_changes_no_value(lag):
    calls: dict = {}

    def on_slave(slave):
        name = slave.instanceName

        def wrap(function, fn):
            def counted(*args):
                calls[(name, function)] = calls.get((name, function), 0) + 1
                return fn(*args)
            return counted
        wrap_functions(slave, wrap)

    exp = Experiment(stop_time=5.0, step_size=H)
    plain = CoSimulation(chain(lag)).run(exp)
    watched = CoSimulation(chain(lag), on_slave=on_slave).run(exp)
    assert np.array_equal(plain.values, watched.values)
    assert calls[("a", "fmi2DoStep")] == calls[("b", "fmi2DoStep")] == exp.n_steps
    assert calls[("a", "fmi2Instantiate")] == calls[("b", "fmi2Instantiate")] == 1


@pytest.mark.parametrize("algorithm", [Algorithm.GAUSS_SEIDEL, Algorithm.JACOBI])
def test_the_generated_step_loop_takes_any_instance_name_and_gives_the_same_bits(lag, algorithm):
    # the loop is generated as source per plan: names are data in it, never code
    odd = ("a'\"{t}\\", "b) ; raise SystemExit #  ß")
    plain = CoSimulation(chain(lag)).run(Experiment(stop_time=5.0, step_size=H, algorithm=algorithm))
    system = System((Component(odd[0], lag, {"T": T, "u": 1.0}), Component(odd[1], lag, {"T": T})),
                    (Connection((odd[0], "y"), (odd[1], "u")),))
    res = CoSimulation(system).run(Experiment(stop_time=5.0, step_size=H, algorithm=algorithm))
    assert res.status is RunStatus.OK
    assert res.names == [n.replace("a.", odd[0] + ".", 1) if n.startswith("a.") else odd[1] + n[1:]
                         for n in plain.names]
    assert np.array_equal(plain.values.view(np.uint64), res.values.view(np.uint64))


def test_an_exception_inside_a_call_names_the_fmu_the_call_and_the_time_and_keeps_the_rows(lag):
    def on_slave(slave):
        if slave.instanceName != "b":
            return
        count = [0]

        def wrap(function, fn):
            if function != "fmi2DoStep":
                return fn

            def failing(*args):
                count[0] += 1
                if count[0] == 4:
                    raise OSError("the library went away")
                return fn(*args)
            return failing
        wrap_functions(slave, wrap)

    exp = Experiment(stop_time=5.0, step_size=H)
    res = CoSimulation(chain(lag), on_slave=on_slave).run(exp)
    assert res.status is RunStatus.ERROR
    err = res.error
    assert (err.instance, err.function, err.status, err.time) == ("b", "fmi2DoStep", 3, 1.5)
    assert "OSError: the library went away" in str(err)
    assert len(res.time) == 4 and np.all(np.isfinite(res.values))   # t = 0 .. 1.5 kept


def test_causal_order_breaks_a_loop_only_at_an_fmu_without_feedthrough(lag):
    loop = System((Component("a", lag), Component("b", lag)),
                  (Connection(("a", "y"), ("b", "u")), Connection(("b", "e"), ("a", "u"))))
    assert causal_order(loop, {"a": False, "b": True}) == ["a", "b"]
    assert causal_order(loop, {"a": True, "b": False}) == ["b", "a"]
    with pytest.raises(ConfigurationError, match="algebraic loop"):
        causal_order(loop, {"a": True, "b": True})
    # the master reads feedthrough per FMU (e depends on u): the loop needs the order given
    with pytest.raises(ConfigurationError, match="algebraic loop"):
        CoSimulation(loop).run(Experiment(stop_time=2.0, step_size=H))
    given = System(loop.components, loop.connections, order=("a", "b"))
    res = CoSimulation(given).run(Experiment(stop_time=2.0, step_size=H))
    assert res.status is RunStatus.OK and res.order == ["a", "b"]


def test_check_system_lists_every_problem_at_once(lag, tmp_path):
    bad = System((Component("a", lag, {"y": 1.0}), Component("a", lag), Component("c", str(tmp_path / "no.fmu"))),
                 (Connection(("a", "e"), ("a", "y")), Connection(("a", "y"), ("z", "u")),
                  Connection(("a", "y"), ("a", "u")), Connection(("a", "e"), ("a", "u"))))
    iface = {"a": read_interface(lag)[1]}
    problems = check_system(bad, iface)
    text = "\n".join(problems)
    for needle in ("duplicate component names ['a']", "no.fmu", "component 'z' does not exist",
                   "has causality 'output', expected 'input'", "is connected twice",
                   "only parameters and inputs can be set"):
        assert needle in text, needle
    with pytest.raises(ConfigurationError) as info:
        CoSimulation(bad).run(Experiment(stop_time=1.0))
    assert len(info.value.problems) >= 3
