"""The HIL study: the delay-margin computation on cases with a known answer, the linearisation against the
models, and a tiny study through the FMUs (zero delay reproduces the plain run, J grows with delay, the
output policy and the interruption rule; a real SIGTERM: tests/auv/test_reliability_round3.py)."""
from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from auvcosim.models import controllers as ctl
from auvcosim.models.params import PAPER
from auvcosim.orchestrator.auv.auv_system import run_cosim
from auvcosim.orchestrator.auv.mission import ControllerCase
from auvcosim.orchestrator.cosim.errors import ConfigurationError, Interrupted
from auvcosim.orchestrator.cosim.interrupt import request_stop
from auvcosim.orchestrator.study import hil_margins as hm
from auvcosim.orchestrator.study.hil import HilConfig, hil_study, mission


def integrator(kh: float, h: float = 1.0) -> hm.LinearLoop:
    """The sampled integrator x_{k+1} = x_k + h u_k under u = -k x: L(z) = k h / (z - 1)."""
    return hm.LinearLoop(np.array([[1.0]]), np.array([[h]]), np.array([[-kh / h]]), h)


def test_the_margin_of_the_sampled_integrator_is_its_closed_form():
    # |L(e^{jw h})| = 1 at w h = 2 asin(k h / 2); the phase there is -(pi/2 + w h / 2)
    for kh in (1.0, 0.9, 0.3):
        m = hm.loop_margin(integrator(kh), 0)
        wc = 2 * math.asin(kh / 2)
        assert m.crossover == pytest.approx(wc, rel=1e-9)
        assert m.phase_margin == pytest.approx(math.pi / 2 - wc / 2, rel=1e-9)
        assert m.delay_steps == pytest.approx((math.pi / 2 - wc / 2) / wc, rel=1e-9)
    # at k h = 1 exactly one step: z^2 - z + 1 = 0 has its roots on the unit circle
    assert hm.loop_margin(integrator(1.0), 0).delay_steps == pytest.approx(1.0, abs=1e-9)
    assert hm.failing_delay(integrator(1.0)) == 1 and hm.loop_margin(integrator(1.0), 0).failing_delay == 1
    assert hm.failing_delay(integrator(0.9)) == 2 == hm.loop_margin(integrator(0.9), 0).failing_delay
    assert hm.failing_delay(integrator(2.5)) == 0          # unstable without any extra delay


def test_the_margin_tends_to_the_continuous_one_less_half_a_step_of_hold():
    k, h = 0.5, 0.01                         # k/s: PM = 90 deg at w = k, delay margin pi / (2k); the hold ~ h/2
    m = hm.loop_margin(integrator(k * h, h), 0)
    assert m.delay_s == pytest.approx(math.pi / (2 * k) - h / 2, rel=1e-4)


def test_zoh_of_a_first_order_lag_and_the_delayed_poles():
    a, b, h = -0.7, 2.0, 0.5
    phi, gam = hm.zoh(np.array([[a]]), np.array([[b]]), h)
    assert phi[0, 0] == pytest.approx(math.exp(a * h)) and gam[0, 0] == pytest.approx((math.exp(a * h) - 1) / a * b)
    loop = hm.LinearLoop(phi, gam, np.array([[-0.3]]), h)
    assert np.allclose(hm.delayed_poles(loop, 0), phi + gam @ loop.K)
    # one step of delay: z^2 - phi z - gam K = 0
    want = np.roots([1.0, -phi[0, 0], -gam[0, 0] * loop.K[0, 0]])
    assert np.allclose(sorted(hm.delayed_poles(loop, 1), key=abs), sorted(want, key=abs))


def test_the_linearisation_is_the_models():
    A, B = hm.plant_jacobians(PAPER, 1.5, 0.33)
    th = PAPER.theta                        # m - X_udot, m - Y_vdot, Iz - N_rdot, -X_uu, -Y_v, -N_r, -Y_r, -N_v
    assert B[3, 2] == pytest.approx(1 / th[2], rel=1e-8) and B[1, 0] == pytest.approx(1 / th[0], rel=1e-8)
    assert A[3, 3] == pytest.approx(-th[5] / th[2], rel=1e-6)          # d r'/d r
    assert A[1, 1] == pytest.approx(-2 * th[3] * 1.5 / th[0], rel=1e-6)  # quadratic surge drag at u = 1.5
    assert A[0, 3] == pytest.approx(1.0)                                # psi' = r
    K = hm.controller_gain(ctl.ControllerConfig(law="pd"), th, 1.5, 0.33, 0.5)
    # PD: tau = -K_D [u~, v~, r~ + Lambda psi~], xi = [psi, u, v, r]
    assert np.allclose(K, [[0, -5000, 0, 0], [0, 0, -5000, 0], [-500, 0, 0, -5000]], atol=1e-4)


def test_a_bad_study_configuration_lists_every_problem():
    with pytest.raises(ConfigurationError) as info:
        HilConfig(delays=(1, 2), drops=(1.0,), jitter=(0.0,), jitter_max_steps=0, workers=0)
    text = str(info.value)
    for part in ("must include 0", "drops", "jitter = (0.0,)", "jitter_max_steps = 0", "workers = 0"):
        assert part in text


TINY = dict(duration=40.0, delays=(0, 1, 3), jitter=(0.5,), drops=(0.5,), noise=(False,),
            cases=(ControllerCase.ASB_PERFECT, ControllerCase.DCAL_PERFECT), workers=2)


def test_a_tiny_study_through_the_fmus(built_fmus, tmp_path):
    out = tmp_path / "hil"
    res = hil_study(HilConfig(**TINY), out, built_fmus["plant"].parent)
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
        "fig_delay.png", "fig_jitter_drop.png", "hil.csv", "margins.csv", "report.md"]
    rows = list(csv.DictReader((out / "hil.csv").open()))
    assert len(rows) == 2 * (3 + 1 + 1) and not res.failed
    by = {(r["case"], r["kind"], r["delay_steps"], r["jitter_probability"], r["drop_rate"]): r for r in res.rows}
    for case in TINY["cases"]:
        name = case.name.lower()
        plain = run_cosim(mission(case, False, TINY["duration"]), built_fmus)[0].indices
        zero = by[(name, "delay", 0, 0.0, 0.0)]
        assert {k: zero[k] for k in plain} == plain                    # bit for bit the plain run
        d1 = by[(name, "delay", 1, 0.0, 0.0)]
        assert d1["J_psi"] > zero["J_psi"] and d1["samples_dropped"] == 0
        assert by[(name, "drop", 0, 0.0, 0.5)]["samples_dropped"] > 0
        assert by[(name, "jitter", 0, 0.5, 0.0)]["samples_late"] > 0
    # ASB (measured velocities in its regressor) is lost at 3 steps, as its linearised loop predicts (<= 2)
    assert by[("asb_perfect", "delay", 3, 0.0, 0.0)]["lost"]
    assert res.predicted[ControllerCase.ASB_PERFECT]["all"] <= 2 < res.predicted[ControllerCase.DCAL_PERFECT]["all"]
    assert res.measured[("asb_perfect", False)] == 3
    text = (out / "report.md").read_text()
    assert "The paper says nothing about delays" in text and "| ASB perfect | 3 |" in text
    margins = list(csv.DictReader((out / "margins.csv").open()))
    assert [m["case"] for m in margins] == ["asb_perfect", "dcal_perfect"]
    assert float(margins[0]["yaw_delay_margin_steps"]) == pytest.approx(
        res.predicted[ControllerCase.ASB_PERFECT]["yaw"].delay_steps, rel=1e-6)


def test_the_study_refuses_a_bad_output_before_running_and_an_interrupt_publishes_the_partial_table(built_fmus,
                                                                                                  tmp_path):
    afile = tmp_path / "a_file"
    afile.write_text("x")
    with pytest.raises(ConfigurationError, match="is an existing file"):
        hil_study(HilConfig(**TINY), afile, built_fmus["plant"].parent)
    out = tmp_path / "hil"
    out.mkdir()
    (out / "hil.csv").write_text("previous")
    cfg = HilConfig(**dict(TINY, workers=1, duration=5.0))
    with pytest.raises(Interrupted):
        hil_study(cfg, out, built_fmus["plant"].parent, progress=lambda k, n: request_stop("SIGTERM"))
    mark, *table = (out / "hil.csv").read_text().splitlines()
    n = 2 * (3 + 1 + 1)
    assert mark == f"# interrupted by SIGTERM: 1 of {n} runs finished; not done: runs 1-{n - 1}"
    rows = list(csv.DictReader(table))
    assert len(rows) == 1 and (rows[0]["case"], rows[0]["kind"], rows[0]["delay_steps"], rows[0]["status"]) == (
        "asb_perfect", "delay", "0", "ok")                             # the first task, the one that finished
    assert not (out / "report.md").exists() and not (out / "margins.csv").exists()


def test_a_watched_run_with_a_link_is_the_plain_run(built_fmus):
    """--step-timeout: the run goes through the watchdog's child, link effect and all, with the same result."""
    from auvcosim.orchestrator.study.hil import build_tasks

    fmus = {k: str(v) for k, v in built_fmus.items()}
    plain = build_tasks(HilConfig(**dict(TINY, duration=10.0)), fmus, (1,))[0]
    watched = build_tasks(HilConfig(**dict(TINY, duration=10.0, step_timeout=60.0)), fmus, (1,))[0]
    assert watched.step_timeout == 60.0 and plain.effect.delay_steps == 1
    from auvcosim.orchestrator.study.hil import run_hil_task

    a, b = run_hil_task(plain), run_hil_task(watched)
    assert a["status"] == b["status"] == "ok"
    keep = ("J_psi", "t_end", "samples_dropped", "stale_steps")
    assert {k: a[k] for k in keep} == {k: b[k] for k in keep}
