"""robots/collision_model_build.py (and robots/capsule_fit.py, its capsules): every robot's shipped
collision_model.toml is what the generator makes now from its URDF and build file; the capsules
enclose what they stand for; a robot without a build file is told what is missing."""

import dataclasses

import numpy as np
import pytest

from lfp_baxter.robots import collision_model_build as build
from lfp_baxter.robots.capsule_fit import enclose
from lfp_baxter.robots.baxter import collision_model_build as baxter_build
from lfp_baxter.robots.description import load_robot

ROBOTS = ("baxter", "panda", "so101")


@pytest.mark.parametrize("name", ROBOTS)
def test_the_shipped_file_is_what_the_generator_makes_now(name):
    robot = load_robot(name)
    assert robot.collision_model_file.read_text() == build.generate(robot), \
        f"{robot.collision_model_file} is stale: run python -m lfp_baxter.robots.collision_model_build --robot {name}"


def test_the_catalogue_s_robots_with_models_and_baxter_s_own_entry_point():
    assert set(build.robots_with_models()) == set(ROBOTS)
    assert baxter_build.ROBOT == "baxter"


def _inside(points, capsules) -> np.ndarray:
    """Per point: inside at least one of the capsules."""
    found = np.zeros(len(points), bool)
    for a, b, r in capsules:
        s = np.clip((points - a) @ (b - a) / max(float((b - a) @ (b - a)), 1e-12), 0, 1)
        found |= np.linalg.norm(points - (a + s[:, None] * (b - a)), axis=1) <= r + 1e-9
    return found


def test_enclose_takes_in_every_point_and_the_solid_between_them():
    rng = np.random.default_rng(0)
    box = rng.uniform(-1, 1, (400, 3)) * [0.1, 0.03, 0.02]  # a long thin box: one capsule along x
    capsules = enclose(box)
    assert _inside(box, capsules).all()
    a, b, r = capsules[0]
    assert r < 0.04 and abs((b - a)[0]) > 0.1  # along the long side, about the short sides' diagonal
    # an L: two bars; cut in two, a capsule each, far thinner than one around both
    ell = np.vstack([rng.uniform(-1, 1, (300, 3)) * [0.1, 0.01, 0.01] + [0.1, 0, 0],
                     rng.uniform(-1, 1, (300, 3)) * [0.01, 0.1, 0.01] + [0, 0.1, 0]])
    pieces = enclose(ell, max_pieces=2, gain=0.85)
    assert len(pieces) == 2 and _inside(ell, pieces).all()
    # points inside the hull (not only the vertices) are enclosed: the cut's faces are covered
    inner = ell[rng.integers(len(ell), size=(2000, 2))]
    mix = rng.uniform(0, 1, (2000, 1))
    between = inner[:, 0] * mix + inner[:, 1] * (1 - mix)
    same_bar = (np.abs(inner[:, 0, 1] - 0.0) < 0.011) & (np.abs(inner[:, 1, 1] - 0.0) < 0.011)
    assert _inside(between[same_bar], pieces).all()


def test_a_robot_without_a_build_file_is_told_what_is_missing(tmp_path):
    robot = dataclasses.replace(load_robot("panda"), folder=tmp_path)
    with pytest.raises(ValueError, match="has no collision_model_build.toml"):
        build.generate(robot)
