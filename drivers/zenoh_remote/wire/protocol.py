"""The whole wire protocol in one import, for code that wants every name in one place.

``docs/zenoh_protocol.md`` is the specification; its reference implementation is split by concept:

* ``keys``: the key expressions of a robot (``Keys``) and the default Zenoh configuration;
* ``framing``: magic, header length, JSON header rules, version and kind, size limits;
* ``fields``: the field types of §4 (number, integer, text, id, joint names, ...);
* ``messages``: a typed object, an encoder and a decoder per kind (§5);
* ``safety``: the bridge's check of a command before it moves (§8);
* ``errors``: ``ProtocolError`` and ``CommandRefused``.

None of them imports Zenoh: they need only numpy, the standard library and this repository's
plain-data modules (``lfp_baxter.core.types``, ``lfp_baxter.core.errors``, ``lfp_baxter.core.grid``, and ``lfp_baxter.core.driver_spec`` for the robot-id pattern), so a bridge can vendor
them. This module re-exports their public names (``protocol.Keys``, ``protocol.encode_frame``, ...).
"""

from __future__ import annotations

from lfp_baxter.core.types import EmptyScene, GripperCommand, JointState, JointTrajectory  # noqa: F401
from lfp_baxter.drivers.zenoh_remote.wire.errors import CommandRefused, ProtocolError  # noqa: F401
from lfp_baxter.drivers.zenoh_remote.wire.fields import ID_PATTERN, JOINT_NAME_PATTERN, MAX_TEXT_CHARS  # noqa: F401
from lfp_baxter.drivers.zenoh_remote.wire.framing import (  # noqa: F401
    BODY_KINDS,
    DEFAULT_MAX_BYTES,
    KINDS,
    MAGIC,
    MAX_HEADER_BYTES,
    MAX_JSON_INT_DIGITS,
    MAX_MESSAGE_BYTES,
    PREFIX_BYTES,
    PROTOCOL_VERSION,
    SUPERSEDED,
    Message,
    MiB,
    decode,
    max_message_bytes,
    peek_version,
    refusal_for_version,
    version_refusal,
)
from lfp_baxter.drivers.zenoh_remote.wire.keys import KEY_NAMES, ROBOT_ID_PATTERN, Keys, check_robot_id, zenoh_config  # noqa: F401
from lfp_baxter.drivers.zenoh_remote.wire.messages import *  # noqa: F401,F403
from lfp_baxter.drivers.zenoh_remote.wire.safety import (  # noqa: F401
    AT_REST_RAD_S,
    MAX_TRAJECTORY_DURATION_S,
    SEGMENT_JOIN_TOLERANCE_RAD,
    VELOCITY_SLACK,
    check_pick_place_command,
    check_trajectory_command,
)
