"""bench --hil: the split's costs are measured and printed (values are wall times: not asserted)."""
import math

import pytest

from auvcosim.orchestrator.cosim import hosts


def test_bench_hil_smoke(built_fmus):
    try:
        hosts.require("ecospy")
    except hosts.HostMissing as exc:
        pytest.skip(str(exc))
    from auvcosim.orchestrator.study.bench import bench_hil, format_table

    hil = bench_hil(built_fmus, duration=5.0, repeats=1)
    for name in ("inprocess", "isolated", "remote"):
        assert hil[name]["per_step_s"] > 0 and hil[name]["start_s"] > 0 and math.isfinite(hil[name]["start_s"])
    assert math.isfinite(hil["isolated_extra_per_step_s"]) and "realtime_remote" not in hil
    text = format_table({"mission_s": 5.0, "cosim_s": 1.0, "inprocess_s": 1.0, "repeats": 1,
                         "machine": {"cpu_count": 2, "python": "3", "numpy": "1", "platform": "x"}, "hil": hil})
    assert "controller isolated" in text and "controller on 127.0.0.1:" in text
