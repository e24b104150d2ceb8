"""The suite's faults: every kind on every target it names, and bad ones refused by name."""

import pytest

from bench.faults.scenarios import DROP_SECONDS, Fault, full_settings, scenarios, short_settings
from lfp_baxter.drivers.baxter_ros.stand_in.robot_state import DROPPABLE_TOPICS


def test_the_full_suite_drops_every_topic_for_each_length_and_breaks_every_process():
    ros = scenarios("ros")
    assert {(f.target, f.seconds) for f in ros if f.kind == "drop"} == {(t, s) for t in DROPPABLE_TOPICS
                                                                          for s in DROP_SECONDS}
    assert {f.target for f in ros if f.kind == "kill"} == {f.target for f in ros if f.kind == "pause"} == {
        "rosmaster", "stand_in", "bridge", "client"}
    assert {f.target for f in scenarios("sim") if f.kind == "kill"} == {"bridge", "client"}
    assert {f.seconds for f in ros if f.kind == "cut"} == set(DROP_SECONDS)
    names = [f.name for f in full_settings().faults]
    assert len(names) == len(set((f.chain, f.name) for f in full_settings().faults))


def test_the_short_settings_have_every_kind_and_short_drops():
    short = short_settings()
    assert {f.kind for f in short.faults} == {"drop", "kill", "pause", "cut"}
    assert max(f.seconds for f in short.faults if f.kind in ("drop", "cut")) <= 0.5


@pytest.mark.parametrize("args, words", [(("moon", "kill", "bridge", 1), "unknown chain"),
                                         (("ros", "melt", "bridge", 1), "unknown fault kind"),
                                         (("sim", "drop", "camera", 1), "targets one of nothing"),
                                         (("ros", "kill", "camera", 1), "not 'camera'"),
                                         (("ros", "cut", "link", -1), "seconds")])
def test_a_bad_fault_is_refused_by_name(args, words):
    with pytest.raises(ValueError, match=words):
        Fault(*args)
