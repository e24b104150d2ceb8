"""How often a topic's messages come, as ``rostopic hz`` says, counting distinct header stamps:
``python -m lfp_baxter.drivers.baxter_ros.topic_rate /robot/joint_states 5`` prints one JSON line.

A node of its own (rospy allows one per process), on the master ``ROS_MASTER_URI`` names.
"""

from __future__ import annotations

import json
import sys
import threading
import time

from lfp_baxter.drivers.baxter_ros.ros_python import import_ros

__all__ = ["main", "measure_rate"]


def measure_rate(topic: str, seconds: float, message_type=None) -> dict:
    """Messages on ``topic`` over ``seconds``: how many, how many distinct stamps, per second."""
    rospy = import_ros()
    if message_type is None:
        from sensor_msgs.msg import JointState as message_type  # ROS's, like rospy: only where ROS is
    stamps: list[float] = []
    lock = threading.Lock()

    def on_message(msg) -> None:
        with lock:
            stamps.append(msg.header.stamp.to_sec())

    rospy.init_node("lfp_topic_rate", anonymous=True, disable_signals=True)
    subscriber = rospy.Subscriber(topic, message_type, on_message, queue_size=1000, tcp_nodelay=True)
    deadline = time.monotonic() + 10.0
    while not stamps and time.monotonic() < deadline:  # the first message starts the count
        time.sleep(0.005)
    with lock:
        stamps.clear()
    time.sleep(seconds)
    subscriber.unregister()
    with lock:
        count, distinct = len(stamps), len(set(stamps))
        gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    return {"topic": topic, "seconds": seconds, "messages": count, "distinct_stamps": distinct,
            "hz": distinct / seconds, "largest_gap_s": max(gaps) if gaps else None}


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m lfp_baxter.drivers.baxter_ros.topic_rate TOPIC SECONDS", file=sys.stderr)
        return 2
    print(json.dumps(measure_rate(args[0], float(args[1]))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
