"""Which of the robot's topics has gone silent: a fault that passes by itself once it speaks again.

``BaxterRosHardware`` notes each message of the topics it watches this way (the gripper's
state, the camera, the trajectory action server's status); the joint states have their own,
shorter bound (``state_timeout_s``); ``/robot/state`` is not watched (Baxter enforces its e-stop
itself, and a bridge in fault would refuse every command until it spoke again). A topic never
heard is not silent: ``open`` waits for the first of each.
"""

from __future__ import annotations

import threading
import time

__all__ = ["TopicSilence"]


class TopicSilence:
    def __init__(self, timeout_s: float) -> None:
        self.timeout_s = timeout_s
        self._heard: dict[str, float] = {}  # topic -> when its latest message came (monotonic)
        self._lock = threading.Lock()

    def heard(self, topic: str) -> None:
        with self._lock:
            self._heard[topic] = time.monotonic()

    def first_silent(self) -> str | None:
        """The first topic (in the order first heard) silent past ``timeout_s``, in words; or None."""
        now = time.monotonic()
        with self._lock:
            for topic, heard in self._heard.items():
                if now - heard > self.timeout_s:
                    return f"nothing on {topic} for {now - heard:.1f} s (more than {self.timeout_s:g} s)"
        return None
