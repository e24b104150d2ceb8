"""Baxter over ROS with the stand-in's extras: what ``lfp bridge --backend baxter`` serves.

``BaxterWithStandInExtras`` is ``BaxterRosHardware`` (a real Baxter's hardware) plus what only
the stand-in offers, on its ``/baxter_stand_in`` topics (``SimTopics``): ``reset_puck``,
``empty_scene`` and ``inject`` (faults on demand, for tests). Whether the robot behind the master
is the stand-in is known once it is open (the stand-in publishes its reply topic; a real Baxter
has no such topic): on a real Baxter this is ``BaxterRosHardware`` exactly, serving neither
extra, so one bridge command serves both.
"""

from __future__ import annotations

import json

import numpy as np

from lfp_baxter.core.errors import DriverError
from lfp_baxter.core.types import EmptyScene
from lfp_baxter.drivers.baxter_ros.conversions import image_to_rgb
from lfp_baxter.drivers.baxter_ros.hardware import BaxterRosConfig, BaxterRosHardware
from lfp_baxter.drivers.baxter_ros.topics import SimTopics

__all__ = ["BaxterWithStandInExtras"]

_EXTRAS = ("reset_puck", "empty_scene")


class BaxterWithStandInExtras(BaxterRosHardware):
    def __init__(self, config: BaxterRosConfig | None = None, sim_topics: SimTopics = SimTopics()) -> None:
        super().__init__(config)
        self.sim_topics = sim_topics
        self.on_stand_in = False  # known once open
        self._replies: dict[str, dict] = {}
        self._images: dict[str, np.ndarray] = {}

    def describe(self) -> dict:
        return {**super().describe(), "stand_in": self.on_stand_in}

    def open(self) -> None:
        if self._rospy is not None:
            return
        super().open()
        rospy, s = self._rospy, self.sim_topics
        # The ros extra's, as in BaxterRosHardware.open.
        from sensor_msgs.msg import Image
        from std_msgs.msg import String

        self.on_stand_in = s.reply in dict(rospy.get_published_topics())
        if not self.on_stand_in:
            return
        self._request = rospy.Publisher(s.request, String, queue_size=10)
        self._subscribers += [rospy.Subscriber(s.reply, String, self._on_reply, queue_size=20),
                              rospy.Subscriber(s.images, Image, self._on_image, queue_size=4, buff_size=2 ** 24)]
        self._wait_for(lambda: self._request.get_num_connections() > 0, self.config.connect_timeout_s,
                       lambda: f"the stand-in does not listen on {s.request}")

    def _on_reply(self, msg) -> None:
        reply = json.loads(msg.data)
        with self._changed:
            self._replies[str(reply.get("id"))] = reply
            self._changed.notify_all()

    def _on_image(self, msg) -> None:
        with self._changed:
            self._images[msg.header.frame_id] = image_to_rgb(msg)
            self._changed.notify_all()

    def serves(self, name: str) -> bool:
        return name in _EXTRAS and self.on_stand_in

    def _ask(self, op: str, timeout_s: float = 10.0, **fields) -> dict:
        """Send the stand-in request ``op`` and return its reply (with its ``id``); DriverError if it failed."""
        if not self.on_stand_in:
            raise DriverError(f"{op} is the simulation's; this robot has no {self.sim_topics.prefix}")
        self._sequence += 1
        request_id = f"{self.config.node_name}-{id(self)}-{self._sequence}"
        self._request.publish(json.dumps({"id": request_id, "op": op, **fields}))
        self._wait_for(lambda: request_id in self._replies, timeout_s, f"no reply to {op}")
        reply = self._replies.pop(request_id)
        if not reply["ok"]:
            raise DriverError(f"{op}: {reply['error']}")
        return {"id": request_id, **reply}

    def reset_puck(self, cell, arm_position: np.ndarray | None = None) -> None:
        reply = self._ask("reset_puck", cell=[int(cell.x), int(cell.y)],
                          arm_position=None if arm_position is None else np.asarray(arm_position, dtype=float).tolist())
        self._moved_until(float(reply.get("stamp", self.clock())))

    def empty_scene(self) -> EmptyScene:
        reply = self._ask("empty_scene")
        keys = (f"{reply['id']}/grid", f"{reply['id']}/background")
        self._wait_for(lambda: all(k in self._images for k in keys), 10.0, "no empty-scene images")
        grid, background = (self._images.pop(k) for k in keys)
        return EmptyScene(grid_image=grid, background=background, stamp=self.clock())

    def inject(self, fault: str) -> None:
        """The stand-in's faults on demand (tests): ``estop``, ``release_estop``, ``drop:camera``, ..."""
        self._ask("inject", fault=fault)
