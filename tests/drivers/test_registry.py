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
