"""Joint states as the kit keeps them (``Arrived``), built for the conformance modules' tests."""

from __future__ import annotations

import numpy as np

from lfp_baxter.core.types import JointState
from lfp_baxter.drivers.zenoh_remote.client.transport import Arrived

ARM = tuple(f"right_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2"))
FINGERS = ("r_gripper_l_finger_joint", "r_gripper_r_finger_joint")


def state(stamp: float, arm, opening: float | None = None, at: float | None = None) -> Arrived:
    """A joint state of the arm at ``arm`` (7 positions), the fingers ``opening`` m open (None:
    no finger joints), stamped ``stamp``, arrived at ``at`` (default: the stamp)."""
    names, position = ARM, list(np.asarray(arm, float))
    if opening is not None:
        names, position = ARM + FINGERS, position + [opening, -opening]
    return Arrived(stamp if at is None else at, JointState(names, np.array(position), np.zeros(len(names)), stamp))
