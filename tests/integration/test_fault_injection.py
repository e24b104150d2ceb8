"""The fault-injection suite's short settings (bench/fault_suite.py --short): a few faults of each
kind landed mid-carry on evaluations through the ROS chain (a real rosmaster, the Baxter
stand-in, the Baxter bridge) and the sim chain (the sim bridge), each through a link proxy.
Every fault must end in a run that went on by itself with at most one failed start (with its
reason), no start lost or scored twice, and the next command within 2 s of the fault's end."""

import pytest

pytest.importorskip("rospy")

from bench.fault_suite import run_suite  # noqa: E402
from bench.faults.scenarios import short_settings  # noqa: E402


@pytest.mark.slow
def test_every_short_fault_recovers_with_no_start_lost_or_scored_twice(tmp_path):
    settings = short_settings()
    verdicts = run_suite(settings, tmp_path)
    assert [v["fault"]["name"] for v in verdicts] == [f.name for f in settings.faults]
    for v in verdicts:
        name = f"{v['fault']['chain']}: {v['fault']['name']}"
        assert v["lost"] == [] and v["twice"] == [], (name, v)
        assert not v["hung"] and v["went_on"], (name, v)
        assert len(v["failed"]) <= 1 and all(f["error"] for f in v["failed"]), (name, v)
        assert v["recovery_s"] is not None and v["recovery_s"] <= 2.0, (name, v)
