"""Baxter's own ROS message types, made by genpy from the definitions in ``definitions/``.

Debian packages ROS 1's core messages (``std_msgs``, ``sensor_msgs``, ``trajectory_msgs``,
``actionlib_msgs``) but not Baxter's (``baxter_core_msgs``) nor ``control_msgs``. Their
definitions are written out here as the robot's SDK has them, and genpy builds the Python classes
from them when this module is first imported (``genpy.dynamic``, what rosbag does with a bag's
types): no build step, and the classes are genpy's own. A ROS master refuses a connection whose
MD5 sum differs from the other side's, so the sums must equal the real robot's;
``tests/drivers/baxter_ros/test_baxter_messages.py`` compares them with the published ones.

The ``.action`` file is expanded as ``genaction`` does (Goal, Result, Feedback; ActionGoal,
ActionResult, ActionFeedback with their header and status; the Action holding the three).
"""

from __future__ import annotations

import importlib
import re
from pathlib import Path
from types import SimpleNamespace

from lfp_baxter.drivers.baxter_ros.ros_python import import_ros

DEFINITIONS = Path(__file__).with_name("definitions")
_SEPARATOR = "=" * 80

__all__ = ["DEFINITIONS", "action_definitions", "baxter_core_msgs", "control_msgs", "message_class",
           "own_definitions"]


def action_definitions(package: str, name: str, text: str) -> dict[str, str]:
    """The seven message definitions an action ``text`` expands to, by full type name."""
    parts = re.split(r"^---\s*$", text, flags=re.MULTILINE)
    if len(parts) != 3:
        raise ValueError(f"{package}/{name}.action must have 3 parts (goal, result, feedback) separated by "
                         f"'---', got {len(parts)}")
    goal, result, feedback = parts
    full = f"{package}/{name}"
    return {
        f"{full}Goal": goal,
        f"{full}Result": result,
        f"{full}Feedback": feedback,
        f"{full}ActionGoal": f"Header header\nactionlib_msgs/GoalID goal_id\n{name}Goal goal\n",
        f"{full}ActionResult": f"Header header\nactionlib_msgs/GoalStatus status\n{name}Result result\n",
        f"{full}ActionFeedback": f"Header header\nactionlib_msgs/GoalStatus status\n{name}Feedback feedback\n",
        f"{full}Action": (f"{name}ActionGoal action_goal\n{name}ActionResult action_result\n"
                          f"{name}ActionFeedback action_feedback\n"),
    }


def own_definitions() -> dict[str, str]:
    """Every definition in ``definitions/`` (actions expanded), by full type name."""
    found: dict[str, str] = {}
    for path in sorted(DEFINITIONS.glob("*/*")):
        package = path.parent.name
        if path.suffix == ".msg":
            found[f"{package}/{path.stem}"] = path.read_text()
        elif path.suffix == ".action":
            found.update(action_definitions(package, path.stem, path.read_text()))
    return found


def _field_types(package: str, text: str) -> list[str]:
    """The message types ``text``'s fields use, as full names (builtins left out)."""
    import genmsg.msgs  # ROS's (the ros extra); DEFINITIONS and the parsing above load without it

    used = []
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if not line or "=" in line:
            continue
        base = genmsg.msgs.bare_msg_type(line.split()[0])
        if genmsg.msgs.is_builtin(base):
            continue
        used.append(genmsg.msgs.resolve_type(base, package))
    return used


def _installed_definitions(type_name: str) -> dict[str, str]:
    """A type Debian ships, and everything it uses, from its class's full text."""
    package, name = type_name.split("/")
    cls = getattr(importlib.import_module(f"{package}.msg"), name)
    chunks = cls._full_text.split("\n" + _SEPARATOR + "\n")
    found = {type_name: chunks[0]}
    for chunk in chunks[1:]:
        header, _, body = chunk.partition("\n")
        found[header.removeprefix("MSG: ").strip()] = body
    return found


def _catalogue(type_name: str, own: dict[str, str]) -> str:
    """``type_name``'s definition followed by every type it uses, as genpy reads a bag's."""
    known: dict[str, str] = {}
    order: list[str] = []

    def visit(name: str) -> None:
        if name in known:
            return
        if name in own:
            known[name] = own[name]
        else:
            for installed, text in _installed_definitions(name).items():
                known.setdefault(installed, text)
                if installed != name and installed not in order:
                    order.append(installed)
        if name not in order:
            order.append(name)
        for used in _field_types(name.split("/")[0], known[name]):
            visit(used)

    visit(type_name)
    return known[type_name] + "".join(f"\n{_SEPARATOR}\nMSG: {name}\n{known[name]}"
                                     for name in order if name != type_name)


def _build() -> dict[str, type]:
    import_ros()
    import genpy.dynamic  # ROS's, as above

    own = own_definitions()
    classes: dict[str, type] = {}
    catalogues = {name: _catalogue(name, own) for name in own}
    # The largest first, so that a type inside another (an action's Goal) is that one's class.
    for name in sorted(own, key=lambda n: -len(catalogues[n])):
        if name not in classes:
            classes.update(genpy.dynamic.generate_dynamic(name, catalogues[name]))
    return {name: cls for name, cls in classes.items() if name in own}


_CLASSES: dict[str, type] | None = None


def message_class(type_name: str) -> type:
    """The genpy class of one of ``definitions/``'s types, e.g. ``baxter_core_msgs/JointCommand``."""
    global _CLASSES
    if _CLASSES is None:
        _CLASSES = _build()
    try:
        return _CLASSES[type_name]
    except KeyError:
        raise KeyError(f"{type_name!r} is not defined in {DEFINITIONS} (defined: {sorted(_CLASSES)})") from None


def _namespace(package: str) -> SimpleNamespace:
    return SimpleNamespace(**{name.split("/")[1]: message_class(name) for name in own_definitions()
                              if name.startswith(package + "/")})


def baxter_core_msgs() -> SimpleNamespace:
    """``baxter_core_msgs``'s classes: ``.JointCommand``, ``.AssemblyState``, ..."""
    return _namespace("baxter_core_msgs")


def control_msgs() -> SimpleNamespace:
    """``control_msgs``'s classes: ``.FollowJointTrajectoryAction``, ``...Goal``, ..."""
    return _namespace("control_msgs")
