"""core/driver_spec.py: the --driver string parsed into a typed spec; the robot of a sim."""

import pytest

from lfp_baxter.core.driver_spec import DEFAULT_DRIVER, DEFAULT_SIM_ROBOT, SimSpec, parse_driver_spec


def test_the_default_is_the_sim_with_baxter_and_its_text_stays_sim():
    spec = parse_driver_spec(DEFAULT_DRIVER)
    assert spec == SimSpec() and spec.robot == DEFAULT_SIM_ROBOT == "baxter"
    assert spec.text == "sim" == DEFAULT_DRIVER


@pytest.mark.parametrize("text, robot, motion, perturbation", [
    ("sim+robot=panda", "panda", "arm", None),
    ("sim+kinematic+robot=so101", "so101", "kinematic", None),
    ("sim+robot=panda+perturb=light=0.6", "panda", "arm", "light=0.6"),
    ("sim+robot=baxter", "baxter", "arm", None),
])
def test_a_sim_names_its_robot(text, robot, motion, perturbation):
    spec = parse_driver_spec(text)
    assert (spec.robot, spec.motion, spec.perturbation) == (robot, motion, perturbation)
    assert parse_driver_spec(spec.text) == spec
    assert ("robot=" in spec.text) == (robot != "baxter")  # Baxter's text is what it was


@pytest.mark.parametrize("text", ["sim+robot=", "sim+robot=a+robot=b", "sim+robot=pan da", "sim+robot=../etc"])
def test_a_bad_robot_option_is_refused(text):
    with pytest.raises(ValueError, match="at most one robot=NAME"):
        parse_driver_spec(text)
