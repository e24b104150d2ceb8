"""The conformance kit: what a bridge must do to stand in for the robot (docs/zenoh_protocol.md).

``run_conformance("zenoh://HOST:PORT/ROBOT_ID")`` opens its own Zenoh session to the bridge
(``probe.ProbeLink``: the client's ``BridgeLink``, keeping all that arrives) and speaks the wire protocol directly (``protocol``): it publishes
heartbeats itself and builds the bad commands byte by byte, so a bridge that misbehaves is caught
rather than hidden by the client-side checks of ``ZenohDriver``. It returns one
:class:`CheckResult` per check; ``lfp bridge-check`` prints them as a table.

Every wait is bounded (the protocol's own reply timeouts, or a few seconds at most), so a dead or
hung bridge fails its checks with "no reply within X s" and never hangs the caller.

Moves are small and slow, meant to be run against a real Baxter: the motion checks turn the
wrist roll (``right_w2``) by 0.05 rad over 2.5 s and are stopped part way; the pick_place checks
turn it 0.025 rad, close the gripper, turn it 0.025 rad further, open the gripper and turn it
back (a real gripper really closes and opens: keep fingers and objects clear of it), and one of
them is stopped in its carry. Every command the kit expects to be refused would, if a faulty
bridge accepted it, first hold the arm still for ``dwell_s`` (1 s), and the kit sends ``stop`` at
once when a refused command is accepted; the exceptions are the discontinuous start, which puts
the first point 0.05 rad from the measured wrist roll, and the discontinuous pick_place, whose
carry starts 0.05 rad from where its first segment (a 1 s hold) ends. The checks of what the
robot does (tracking, timing, measured speeds, the camera's latency and frame age) watch one turn
of the wrist roll run to its end, 0.06 rad in 2 s, frames taken all along; ``gripper_moves``
closes and opens the gripper, and the pick_place of ``pick_place_succeeds`` is judged for its
tracking and for when the fingers act (``pick_place_tracking``, ``pick_place_grasp``). ``motion=False``
(``--no-motion``) skips the checks that move a conforming arm; ``gripper=False``
(``--no-gripper``) the ones that move its gripper (GRIPPER_CHECKS: a pick_place cannot be sent
without its gripper events).

One module per concept: ``address`` (the URL), ``settings`` (what is demanded), ``probe`` (the
link and what arrives on it), ``kit`` (what the checks share), the checks by concern (``streams``,
``refusals``, ``stopping``, ``moving``, ``pick_place``, ``reconnection``, ``replies``; what the
robot does: ``watched_motion`` (the motion they share), ``tracking``, ``camera_latency``,
``gripper_motion``), ``checks`` (the one list of them), ``runner`` and ``report``.
"""

from lfp_baxter.drivers.zenoh_remote.conformance.address import parse_bridge_url
from lfp_baxter.drivers.zenoh_remote.conformance.checks import CHECK_NAMES, CHECKS, GRIPPER_CHECKS, MOTION_CHECKS, Check
from lfp_baxter.drivers.zenoh_remote.conformance.defaults import default_arm_limits, default_frame_size
from lfp_baxter.drivers.zenoh_remote.conformance.report import CheckResult, format_row, format_table, table_header
from lfp_baxter.drivers.zenoh_remote.conformance.runner import run_conformance
from lfp_baxter.drivers.zenoh_remote.conformance.settings import Settings

__all__ = ["CHECKS", "CHECK_NAMES", "GRIPPER_CHECKS", "MOTION_CHECKS", "Check", "CheckResult", "Settings",
           "default_arm_limits", "default_frame_size", "format_row", "format_table", "parse_bridge_url",
           "run_conformance", "table_header"]
