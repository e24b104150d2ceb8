"""The queries that are not motion commands (docs/zenoh_protocol.md §5): the gripper, the camera's
frame, and a simulation's ``sim/reset_puck`` and ``sim/empty_scene``.

``DeviceQueries`` is a part of ``server.Bridge`` (its state, lock, hardware and refusals).
"""

from __future__ import annotations

from lfp_baxter.core.errors import DriverError
from lfp_baxter.drivers.zenoh_remote.bridge.replies import failed
from lfp_baxter.drivers.zenoh_remote.wire import messages
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError

__all__ = ["DeviceQueries"]


class DeviceQueries:
    """The bridge's gripper, camera and simulation handlers."""

    def _on_gripper(self, data: bytes) -> bytes:
        """§5 gripper: accepted in every state but fault; replies when the fingers have moved."""
        try:
            command = messages.decode_gripper(data)
        except ProtocolError as error:
            return self._refused(failed(str(error)), str(error))
        fault = self._fault_reason()
        if fault:
            return self._refused(failed(f"bridge in fault: {fault}"), fault)
        try:
            self.hardware.gripper(command)
        except DriverError as error:  # if this put the robot in fault, the status turns to fault
            self._publish_status()
            return self._refused(failed(f"gripper: {error}"), str(error))
        return messages.encode_reply(True)

    def _on_camera(self, data: bytes) -> bytes:
        """§5 frame_request: the latest camera frame, as the camera gives it (arm not removed)."""
        try:
            messages.decode_frame_request(data)
        except ProtocolError as error:
            return self._refused(failed(str(error)), str(error))
        try:
            frame = self.hardware.camera_frame()
            image, stamp = frame.image, frame.stamp
        except DriverError as error:
            return self._refused(failed(f"no frame: {error}"), str(error))
        if self.recorder is not None:
            self.recorder.log_camera_frame(image, stamp)
        return messages.encode_frame(image, stamp)

    def _on_reset_puck(self, data: bytes) -> bytes:
        """sim/reset_puck: the puck into a cell, the arm set where the client's planner put it."""
        try:
            request = messages.decode_reset_puck(data)
            arm = request.arm_position
            if arm is not None:  # the arm's own limits (its joint count too), as for a trajectory
                self.limits.check_positions(arm, "reset_puck.arm_position")
        except (ProtocolError, DriverError) as error:
            return self._refused(failed(str(error)), str(error))
        return self._exclusively("reset_puck", lambda: self.hardware.reset_puck(request.cell, arm),
                                 lambda _: messages.encode_reply(True))

    def _on_empty_scene(self, data: bytes) -> bytes:
        """sim/empty_scene: grid image and background, the sim's state put back afterwards."""
        try:
            messages.decode_empty_scene_request(data)
        except ProtocolError as error:
            return self._refused(failed(str(error)), str(error))
        return self._exclusively("empty_scene", self.hardware.empty_scene, messages.encode_empty_scene)

    def _exclusively(self, what: str, job, encode) -> bytes:
        """Run a simulation query that moves things, with no command executing meanwhile."""
        with self._lock:
            busy = (f"busy: executing {self._execution.kind} {self._execution.id}" if self._execution is not None
                    else f"busy: {self._exclusive}" if self._exclusive is not None else None)
            if busy is None:
                self._exclusive = what
        if busy is not None:
            return self._refused(failed(f"{what}: {busy}"), busy)
        try:
            return encode(job())
        except DriverError as error:
            self._publish_status()
            return self._refused(failed(f"{what}: {error}"), str(error))
        finally:
            with self._lock:
                self._exclusive = None
