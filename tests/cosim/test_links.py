"""Link effects (delay, jitter, drops) in the generic master, on the neutral lag FMU (tests/fmus/demo_fmu).

The demo lag is an exact zero-order-hold map with no direct feedthrough, so the input the master gives
the downstream lag at each step can be read back from its output: with a link on a.y -> b.u, b must be
the lag driven by the samples the link's schedule says arrived -- under Gauss-Seidel and Jacobi.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from auvcosim.fmus.build import build_fmu
from auvcosim.orchestrator.cosim import steploop
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.links import link_schedule
from auvcosim.orchestrator.cosim.master import CoSimulation
from auvcosim.orchestrator.cosim.ssp import export_ssp
from auvcosim.orchestrator.cosim.system import (
    Algorithm,
    Component,
    Connection,
    Experiment,
    LinkEffect,
    RunStatus,
    System,
)

DEMO = Path(__file__).resolve().parents[1] / "fmus" / "demo_fmu"
T, H, STOP = 2.0, 0.5, 20.0
N = int(STOP / H)


@pytest.fixture(scope="module")
def lag(tmp_path_factory) -> str:
    return str(build_fmu(DEMO, tmp_path_factory.mktemp("links")))


def chain(lag: str, effect: LinkEffect | None = None) -> System:
    """a (u = sin-free step, 1 held) -> b, with ``effect`` on a.y -> b.u."""
    system = System((Component("a", lag, {"T": T, "u": 1.0}), Component("b", lag, {"T": T})),
                    (Connection(("a", "y"), ("b", "u")),))
    return system if effect is None else system.with_link(("a", "y"), ("b", "u"), effect)


def lag_driven_by(inputs: np.ndarray, kg: float) -> np.ndarray:
    alpha = math.exp(-H / T)
    y = np.zeros(len(inputs) + 1)
    for k, u in enumerate(inputs):
        y[k + 1] = alpha * y[k] + (1.0 - alpha) * kg * u
    return y


def expected_b(a_y: np.ndarray, held: np.ndarray, gauss_seidel: bool) -> np.ndarray:
    """b.y when b's input at step k is sample held[k] (-1: a.y at t0); sample j is a.y[j + 1] under
    Gauss-Seidel (a stepped first), a.y[j] under Jacobi."""
    kg = a_y[1] / (1.0 - math.exp(-H / T))
    sample = (lambda j: a_y[j + 1]) if gauss_seidel else (lambda j: a_y[j])
    return lag_driven_by(np.array([a_y[0] if j < 0 else sample(j) for j in held]), kg)


def run(system, algorithm=Algorithm.GAUSS_SEIDEL):
    return CoSimulation(system).run(Experiment(stop_time=STOP, step_size=H, algorithm=algorithm,
                                               record=(("a", "y"), ("b", "y"))))


# -- the schedule ---------------------------------------------------------------------------------

def test_the_schedule_of_a_pure_delay_holds_the_sample_sent_d_steps_before():
    for d in (0, 1, 3):
        s = link_schedule(LinkEffect(delay_steps=d), 12)
        assert list(s.held) == [k - d if k >= d else -1 for k in range(12)]
        assert not s.dropped.any() and not s.extra.any()


def test_the_schedule_with_jitter_and_drops_is_seeded_monotone_and_never_holds_a_lost_sample():
    e = LinkEffect(delay_steps=2, jitter_probability=0.3, jitter_max_steps=3, drop_rate=0.2, seed=7)
    s, again = link_schedule(e, 5000), link_schedule(e, 5000)
    assert all(np.array_equal(a, b) for a, b in zip(s, again))          # deterministic in the seed
    other = link_schedule(LinkEffect(delay_steps=2, jitter_probability=0.3, jitter_max_steps=3, drop_rate=0.2,
                                     seed=8), 5000)
    assert not np.array_equal(s.dropped, other.dropped)
    assert np.all(np.diff(s.held) >= 0)                                 # the newest arrived sample only
    held = s.held[s.held >= 0]
    assert not s.dropped[held].any()
    k = np.flatnonzero(s.held >= 0)
    assert np.all(s.arrival[s.held[k]] <= k)                            # it had arrived
    assert np.all(k - s.held[k] >= 2)                                   # never sooner than the delay
    jittered = s.extra > 0
    assert set(np.unique(s.extra[jittered])) == {1, 2, 3}
    assert abs(jittered.mean() - 0.3) < 0.03 and abs(s.dropped.mean() - 0.2) < 0.03


def test_runs_that_differ_in_one_effect_share_the_other_effects_draws():
    a = link_schedule(LinkEffect(jitter_probability=0.2, jitter_max_steps=2, drop_rate=0.1, seed=3), 400)
    b = link_schedule(LinkEffect(delay_steps=4, jitter_probability=0.2, jitter_max_steps=2, drop_rate=0.1, seed=3), 400)
    assert np.array_equal(a.dropped, b.dropped) and np.array_equal(a.extra, b.extra)


def test_a_bad_link_effect_lists_every_problem():
    with pytest.raises(ConfigurationError) as info:
        LinkEffect(delay_steps=-1, jitter_probability=1.5, jitter_max_steps=2.5, drop_rate=1.0, seed=-3)
    text = str(info.value)
    assert "5 problems" in text
    for name in ("delay_steps = -1", "jitter_probability = 1.5", "jitter_max_steps = 2.5", "drop_rate = 1.0",
                 "seed = -3"):
        assert name in text
    with pytest.raises(ConfigurationError, match="needs jitter_max_steps >= 1"):
        LinkEffect(jitter_probability=0.1)


# -- in the master ----------------------------------------------------------------------------------

@pytest.mark.parametrize("algorithm", [Algorithm.GAUSS_SEIDEL, Algorithm.JACOBI])
@pytest.mark.parametrize("effect", [LinkEffect(delay_steps=1), LinkEffect(delay_steps=3),
                                    LinkEffect(delay_steps=1, jitter_probability=0.4, jitter_max_steps=2,
                                               drop_rate=0.25, seed=11)])
def test_the_downstream_fmu_steps_on_the_samples_the_schedule_delivers(lag, algorithm, effect):
    res = run(chain(lag, effect), algorithm)
    assert res.status is RunStatus.OK
    held = link_schedule(effect, N).held
    gs = algorithm is Algorithm.GAUSS_SEIDEL
    np.testing.assert_allclose(res["b.y"], expected_b(res["a.y"], held, gs), rtol=1e-12, atol=1e-15)
    plain = run(chain(lag), algorithm)
    assert np.array_equal(res["a.y"], plain["a.y"]) and np.max(np.abs(res["b.y"] - plain["b.y"])) > 1e-3
    (report,) = res.links
    s = link_schedule(effect, N)
    assert report["samples"] == N and report["dropped"] == int(s.dropped.sum())
    assert report["late"] == int((~s.dropped & (s.extra > 0)).sum())
    assert report["link"] == "a -> b" and report["variables"] == ["a.y -> b.u"]
    if effect.delay_steps:
        assert report["delayed"] == N - int(s.dropped.sum())


@pytest.mark.parametrize("algorithm", [Algorithm.GAUSS_SEIDEL, Algorithm.JACOBI])
def test_with_every_effect_zero_the_loop_and_the_results_are_todays(lag, algorithm, monkeypatch):
    sources = []
    compile_loop = steploop.StepLoop.compile_loop

    def spy(self, *args):
        loop = compile_loop(self, *args)
        sources.append(self.loop_source)
        return loop

    monkeypatch.setattr(steploop.StepLoop, "compile_loop", spy)
    plain = run(chain(lag), algorithm)
    zero = run(chain(lag, LinkEffect(jitter_max_steps=4, seed=5)), algorithm)
    assert sources[0] == sources[1] and "lk" not in sources[0]
    assert np.array_equal(plain.values, zero.values) and np.array_equal(plain.time, zero.time)
    assert zero.links == []
    run(chain(lag, LinkEffect(delay_steps=1)), algorithm)
    assert "lk0_0_0(k, sg0_0)" in sources[2] or "lk1_0_0(k, sg1_0)" in sources[2]


def test_with_link_refuses_a_pair_with_no_connection(lag):
    with pytest.raises(ConfigurationError, match="no connection from b to a"):
        chain(lag).with_link(("b",), ("a",), LinkEffect(delay_steps=1))


def test_an_ssp_export_refuses_a_link_effect_it_cannot_carry(lag, tmp_path):
    with pytest.raises(ConfigurationError, match="SSP 1.0 has no link effects"):
        export_ssp(chain(lag, LinkEffect(delay_steps=1)), Experiment(stop_time=1.0), tmp_path / "x.ssp")


def test_the_fmu_container_refuses_a_link_effect_it_cannot_carry(lag, tmp_path):
    from auvcosim.orchestrator.cosim.container import ContainerSpec, build_container

    with pytest.raises(ConfigurationError, match="the FMU Container has no link effects"):
        build_container(chain(lag, LinkEffect(drop_rate=0.1)), ContainerSpec(outputs={"y": ("b", "y")}),
                        tmp_path / "c.fmu")
    assert not (tmp_path / "c.fmu").exists()
