"""drivers/registry.py: a --driver spec opened as its driver; the sim's robot from the catalogue."""

import pytest

from lfp_baxter.core.driver_spec import DEFAULT_SIM_ROBOT


def test_the_default_robot_is_the_catalogues():
    from lfp_baxter.robots.description import DEFAULT_ROBOT

    assert DEFAULT_SIM_ROBOT == DEFAULT_ROBOT


def test_an_unknown_robot_is_refused_when_the_sim_is_opened_naming_the_catalogue():
    from lfp_baxter.drivers.registry import open_driver

    with pytest.raises(ValueError, match="unknown robot 'atlas'; the catalogue .* holds: .*baxter"):
        open_driver("sim+robot=atlas")


def test_a_sim_spec_opens_the_sim_of_its_robot():
    from lfp_baxter.drivers.registry import open_driver

    driver = open_driver("sim+kinematic")
    assert driver.config.robot == "baxter" and driver.hardware.robot.name == "baxter"
    assert driver.config.motion == "kinematic"


# -- bridge backends ---------------------------------------------------------------------------
def _bridge_args(*argv: str):
    import argparse

    from lfp_baxter.drivers.registry import add_bridge_arguments

    parser = argparse.ArgumentParser()
    add_bridge_arguments(parser)
    parser.add_argument("--envelope", default=None)
    parser.add_argument("--no-envelope", action="store_true")
    parser.add_argument("--robot-id", default="baxter")
    parser.add_argument("--port", type=int, default=7447)
    parser.add_argument("--zenoh-config", default=None)
    return parser.parse_args(argv)


def test_every_bridge_backend_module_offers_what_the_registry_reads():
    from lfp_baxter.drivers.registry import BRIDGE_BACKENDS, DEFAULT_BRIDGE_BACKEND
    from lfp_baxter.robots.description import robot_names

    assert DEFAULT_BRIDGE_BACKEND in [b.name for b in BRIDGE_BACKENDS]
    for backend in BRIDGE_BACKENDS:
        module = backend.load()
        assert module.HELP and callable(module.add_arguments) and callable(module.check) and callable(module.hardware)
        assert module.ROBOT is None or module.ROBOT in robot_names()


def test_listing_the_bridge_backends_imports_none_of_their_heavy_parts():
    import subprocess
    import sys

    code = ("import sys; from lfp_baxter.drivers.registry import add_bridge_arguments; import argparse; "
            "add_bridge_arguments(argparse.ArgumentParser()); "
            "print(sorted(m for m in ('mujoco', 'rospy', 'scservo_sdk', 'zenoh', 'cv2') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_an_option_of_another_backend_is_refused_naming_it_and_both_backends():
    from lfp_baxter.drivers.registry import check_bridge_arguments

    with pytest.raises(ValueError, match=r"--serial, --calibration: for --backend so101, not sim"):
        check_bridge_arguments(_bridge_args("--serial", "/dev/x", "--calibration", "c.json", "--no-envelope"))
    with pytest.raises(ValueError, match=r"--camera-topic: for --backend baxter, not so101"):
        check_bridge_arguments(_bridge_args("--backend", "so101", "--camera-topic", "/i", "--no-envelope"))
    with pytest.raises(ValueError, match=r"--realtime-factor: for --backend sim, not baxter"):
        check_bridge_arguments(_bridge_args("--backend", "baxter", "--realtime-factor", "0", "--no-envelope"))


def test_a_backend_serving_one_robot_refuses_another_and_names_the_robot_it_serves():
    from lfp_baxter.drivers.registry import bridge_robot, check_bridge_arguments

    with pytest.raises(ValueError, match="--backend baxter serves the baxter only; --robot panda is for .*sim"):
        check_bridge_arguments(_bridge_args("--backend", "baxter", "--robot", "panda", "--no-envelope"))
    with pytest.raises(ValueError, match="unknown robot 'atlas'"):
        check_bridge_arguments(_bridge_args("--robot", "atlas", "--no-envelope"))
    assert bridge_robot(_bridge_args("--backend", "so101")) == "so101"
    assert bridge_robot(_bridge_args("--robot", "panda")) == "panda"
    assert bridge_robot(_bridge_args()) == "baxter"


def test_a_backends_own_check_and_a_bad_camera_spec_fail_before_anything_opens():
    from lfp_baxter.drivers.registry import check_bridge_arguments

    with pytest.raises(ValueError, match="--camera-topic and --camera"):
        check_bridge_arguments(_bridge_args("--backend", "baxter", "--camera-topic", "/i", "--camera", "usb:0"))
    with pytest.raises(ValueError, match="--serial PORT"):
        check_bridge_arguments(_bridge_args("--backend", "so101", "--no-envelope"))
    with pytest.raises(ValueError, match="camera"):
        check_bridge_arguments(_bridge_args("--camera", "webcam:0"))


def test_the_sim_backend_makes_a_bridge_over_the_robot_named_held_to_no_envelope_when_told():
    from lfp_baxter.drivers.registry import bridge_for, check_bridge_arguments

    args = _bridge_args("--robot", "panda", "--no-envelope", "--realtime-factor", "0", "--robot-id", "arm")
    check_bridge_arguments(args)
    bridge = bridge_for(args)
    try:
        assert bridge.hardware.robot.name == "panda" and bridge.envelope is None
        assert bridge.keys.robot_id == "arm"
    finally:
        bridge.hardware.close()
