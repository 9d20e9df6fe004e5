"""The 6-DOF study (orchestrator/study/reproduce6.py, drift6.py): the drift prediction against the
measurement, and ``reproduce --dof 6`` on a short horizon."""
import csv
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6
from auvcosim.orchestrator.auv.mission import Mission6Config
from auvcosim.orchestrator.cli import main
from auvcosim.orchestrator.study.drift6 import cruise_mission6, measure_drift_rate6, predicted_drift_rate6
from auvcosim.orchestrator.study.reproduce6 import degree_gamma

NOISE6 = s6.Sensor6Config(planar=sn.PAPER_NOISE)


@pytest.fixture(scope="module")
def drift_runs():
    base = Mission6Config(sensors=NOISE6)
    out = {}
    for law in ("asb", "dcal"):
        ctrl = replace(base.controller, law=law, Gamma=degree_gamma(base))
        cm = cruise_mission6(replace(base, controller=ctrl), duration=150.0)
        out[law] = (cm, predicted_drift_rate6(cm), measure_drift_rate6(cm, seeds=range(4)))
    return out


def test_asb_rotational_estimates_drift_at_the_predicted_rate(drift_runs):
    cm, pred, meas = drift_runs["asb"]
    names = cm.structure.names
    for name in ("M[q,q]", "M[r,r]", "D_l[q,q]", "D_l[r,r]"):
        k = names.index(name)
        assert pred.rate[k] > 0.0                                                  # upwards, like 3-DOF theta3, theta6
        tol = max(4.0 * meas.std_error[k], 0.1 * abs(pred.rate[k]))
        assert meas.rate[k] == pytest.approx(pred.rate[k], abs=tol), name
        assert pred.direct[k] > 0.0                                                # the noise products' share


def test_dcal_has_no_noise_driven_drift(drift_runs):
    cm, pred, meas = drift_runs["dcal"]
    assert np.all(pred.direct == 0.0)
    asb = drift_runs["asb"][1]
    th = np.abs(cm.true_theta())
    assert np.max(np.abs(pred.rate) / th) < 1e-6 * np.max(np.abs(asb.rate) / th) + 1e-12
    k = cm.structure.names.index("M[q,q]")
    assert abs(meas.rate[k]) < 0.05 * drift_runs["asb"][2].rate[k]


def test_reproduce_dof6_writes_the_study(tmp_path, capsys, monkeypatch):
    from auvcosim.orchestrator.study import reproduce6 as r6

    short = r6.Reproduce6Config(duration=10.0, drift_seeds=2, drift_duration=10.0, drift_settle=20.0)
    monkeypatch.setattr(r6, "Reproduce6Config", lambda **kw: replace(short, **kw))
    assert main(["reproduce", "--dof", "6", "--out", str(tmp_path), "--seeds", "3", "--workers", "2"]) == 0
    for f in ("table1.csv", "table2.csv", "robustness_table1.csv", "robustness_table2.csv", "drift_variants.csv",
              "drift_rates.csv", "report.md", "results.json", "path3d.png", "depth.png", "attitude.png", "errors.png",
              "estimates.png"):
        assert (tmp_path / f).stat().st_size > 0, f
    rows = list(csv.reader((tmp_path / "table1.csv").open()))
    assert rows[0] == ["index", "ASB adaptive", "ASB perfect", "DCAL adaptive", "DCAL perfect"]
    assert [r[0] for r in rows[1:]] == ["J_uv", "J_r", "J_psi", "J_tau", "J_z", "J_phi", "J_theta"]
    assert all(math.isfinite(float(c)) for r in rows[1:] for c in r[1:])
    assert "6-DOF study written" in capsys.readouterr().out
    # Table 2 over the seeds: mean +- 95 % half-width per case, the seed-0 table's run among them
    seeds = list(csv.reader((tmp_path / "table2_seeds.csv").open()))
    assert seeds[0] == rows[0] and [r[0] for r in seeds[1:]] == [r[0] for r in rows[1:]]
    assert all(" ± " in c for r in seeds[1:] for c in r[1:])
    summary = json.loads((tmp_path / "results.json").read_text())
    assert summary["seeds"] == 3 and summary["failed"] == []
    assert "over 3 noise seeds" in (tmp_path / "report.md").read_text()


def test_the_6dof_jobs_share_seed_0_with_table_2_and_run_on_the_pool_as_serially():
    """build_jobs6: Table 2's runs are the seeds' first (one run each, see reproduce.schedule); the pool
    gives the serial results bit for bit."""
    from auvcosim.orchestrator.study import reproduce as rp
    from auvcosim.orchestrator.study import reproduce6 as r6

    cfg = r6.Reproduce6Config(duration=4.0, seeds=2)
    jobs = r6.build_jobs6(cfg)
    by = {j.label: j for j in jobs}
    for case in r6.CASES:
        tag = case.name.lower()
        assert by[f"6dof/mc/{tag}/0"].mission == by[f"6dof/t2/{tag}"].mission
        assert by[f"6dof/mc/{tag}/0"].bounds == by[f"6dof/t2/{tag}"].bounds
        assert by[f"6dof/mc/{tag}/1"].mission != by[f"6dof/t2/{tag}"].mission
    assert len(rp.schedule(jobs)) == len(jobs) - len(r6.CASES)
    some = [by["6dof/t2/asb_adaptive"], by["6dof/mc/asb_adaptive/1"], by["6dof/variant/ASB, Gamma deg"]]
    serial = rp.run_jobs(some, None, workers=1)
    pooled = rp.run_jobs(some, None, workers=2)
    for label, res in serial.items():
        assert res.status == pooled[label].status == "ok", label
        assert all(res.signals[k].tobytes() == pooled[label].signals[k].tobytes() for k in res.signals), label
        # the indices are sums over the recorded signals: numpy's pairwise sums may group them otherwise in
        # another process (array alignment), so equal signals give indices equal to rounding
        assert res.indices.keys() == pooled[label].indices.keys() and res.indices, label
        assert all(res.indices[k] == pytest.approx(pooled[label].indices[k], rel=1e-12, abs=0.0)
                   for k in res.indices), label


@pytest.mark.parametrize("bad, field", [({"seeds": 1}, "seeds"), ({"workers": 0}, "workers"),
                                        ({"drift_seeds": True}, "drift_seeds")])
def test_the_6dof_study_refuses_bad_seeds_and_workers_naming_them(bad, field):
    from auvcosim.orchestrator.cosim.errors import ConfigurationError
    from auvcosim.orchestrator.study import reproduce6 as r6

    with pytest.raises(ConfigurationError, match=rf"{field} = .* must be an integer"):
        r6.Reproduce6Config(**bad)


def test_committed_6dof_table1_holds_on_this_machine():
    """docs/reproduction6/results.json was written on another machine: Table 1's four 400 s missions, run
    here in-process (the 6-DOF co-simulation equals it bit for bit, tests/auv/test_cosim6.py), print the
    committed cells or are within RESULTS_RTOL of them (fmus/tolerance.py; one ulp of u_c moves these
    indices by at most 8e-15 relative)."""
    from pathlib import Path

    from auvcosim.fmus.tolerance import RESULTS_RTOL, printed_within
    from auvcosim.orchestrator.auv.closed_loop import run_closed_loop
    from auvcosim.orchestrator.study.reproduce import CASES
    from auvcosim.orchestrator.study.reproduce6 import Reproduce6Config, build_jobs6

    committed = json.loads((Path(__file__).resolve().parents[2] / "docs" / "reproduction6" / "results.json")
                           .read_text())["tables"]["table1"]
    jobs = {j.label: j for j in build_jobs6(Reproduce6Config(seeds=2))}
    bad = []
    for i, case in enumerate(CASES):
        J = run_closed_loop(jobs[f"6dof/t1/{case.name.lower()}"].mission).indices
        bad += [f"{row} {case.name}: {J[row]!r} vs {cells[i]}" for row, cells in committed.items()
                if not printed_within(J[row], cells[i])]
    assert bad == [], f"beyond {RESULTS_RTOL}: {bad}"
