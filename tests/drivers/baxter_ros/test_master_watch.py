"""MasterWatch against a real rosmaster killed and started again on its port: the node's
publishers and subscribers are registered with the new master, and a publisher that appears
after the restart reaches the old subscriber (what a stand-in started again after a master
restart needs of the bridge)."""

import subprocess
import sys
import textwrap
import time
import xmlrpc.client

import pytest

pytest.importorskip("rospy")

from lfp_baxter.drivers.baxter_ros.master_watch import MasterWatch  # noqa: E402
from lfp_baxter.drivers.baxter_ros.processes import ros_environment, rosmaster  # noqa: E402
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port  # noqa: E402

# One node per process (rospy's rule): a subscriber with the watch, saying what it hears.
LISTENER = textwrap.dedent("""
    import sys, rospy
    from std_msgs.msg import String
    from lfp_baxter.drivers.baxter_ros.master_watch import MasterWatch
    rospy.init_node("watched_listener", disable_signals=True)
    rospy.Subscriber("/chatter", String, lambda m: print("heard", m.data, flush=True))
    pub = rospy.Publisher("/listener_alive", String, queue_size=1)
    MasterWatch(period_s=0.2).start(rospy)
    print("ready", flush=True)
    sys.stdin.read()
""")
TALKER = textwrap.dedent("""
    import rospy, time
    from std_msgs.msg import String
    rospy.init_node("late_talker", disable_signals=True)
    pub = rospy.Publisher("/chatter", String, queue_size=1)
    for _ in range(100):
        pub.publish("hello")
        time.sleep(0.1)
""")


def _registered(uri: str) -> tuple[set, set]:
    _, _, (publishers, subscribers, _) = xmlrpc.client.ServerProxy(uri).getSystemState("/test")
    return ({t for t, nodes in publishers if "/watched_listener" in nodes},
            {t for t, nodes in subscribers if "/watched_listener" in nodes})


def test_a_restarted_master_learns_the_node_again_and_a_late_publisher_reaches_it():
    port = free_port()
    with rosmaster(port) as uri:
        listener = subprocess.Popen([sys.executable, "-c", LISTENER], env=ros_environment(uri), text=True,
                                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
        assert listener.stdout.readline().strip() == "ready"
        assert "/listener_alive" in _registered(uri)[0]
    try:
        with rosmaster(port) as uri:  # the same port: what every node knows as the master
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline and "/chatter" not in _registered(uri)[1]:
                time.sleep(0.1)
            publishers, subscribers = _registered(uri)
            assert "/listener_alive" in publishers and "/chatter" in subscribers
            talker = subprocess.Popen([sys.executable, "-c", TALKER], env=ros_environment(uri),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            try:
                assert listener.stdout.readline().strip() == "heard hello"
            finally:
                talker.kill()
                talker.wait()
    finally:
        listener.kill()
        listener.wait()


def test_the_period_must_be_positive():
    with pytest.raises(ValueError, match="period_s"):
        MasterWatch(period_s=0)
