"""The MuJoCo backend through the driver interface: real arm motion, blocked moves, bad input."""

import mujoco
import numpy as np
import pytest

from lfp_baxter.drivers.driver_interface import Lifecycle
from lfp_baxter.core.errors import CommandRefusedError, MotionError, NotConnectedError
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.core.types import GripperCommand, JointTrajectory
from lfp_baxter.core.grid import ACTIONS, GRID, Action, Cell

CORNERS = [Cell(0, 0), Cell(14, 0), Cell(0, 8), Cell(14, 8)]
EDGES = [Cell(7, 0), Cell(0, 4), Cell(14, 4), Cell(7, 8)]
INTERIOR = [Cell(7, 4), Cell(3, 6), Cell(11, 2)]


@pytest.fixture(scope="module")
def driver():
    with MujocoSimDriver() as d:
        yield d


def test_every_action_from_sampled_cells_lands_in_the_right_cell(driver):
    for cell in CORNERS + EDGES + INTERIOR:
        for action in ACTIONS:
            expected, moves = GRID.step(cell, action)
            if not moves:
                continue
            driver.reset_puck(cell)
            outcome = driver.perform(action)
            assert outcome.moved and outcome.cell == expected == driver.puck_cell, (cell, action)
            true_cell, distance = driver.true_puck_cell()
            assert true_cell == expected, (cell, action, true_cell)
            assert distance <= 0.005, (cell, action, distance)
            assert outcome.detail["motion"] == "arm" and outcome.duration_s > 0.5
            assert outcome.detail["true_cell"] == expected.as_list()  # the truth, beside what was seen


def test_retracts_are_chosen_by_the_robot_model_and_leave_the_true_puck_in_view(driver, monkeypatch):
    # The search renders nothing, as on a real robot: the robot model and the calibrated camera
    # decide. The sim's segmentation render (its truth) then checks what they chose.
    planner, cells = driver.planner, CORNERS + EDGES + INTERIOR

    def rendered(*args):
        raise AssertionError("the retract search looked at the rendered scene")

    with monkeypatch.context() as patched:
        patched.setattr(driver.camera, "visible_fraction", rendered)
        for cell in cells:
            planner._retracts.pop(cell, None)
            planner._retract_poses.pop(cell, None)
            planner.retract_pose(cell)
    for cell in cells:
        assert driver.true_puck_visible_fraction(cell, planner.retract_pose(cell)) >= 0.99, cell


def test_a_run_of_actions_keeps_the_puck_on_the_cell_centres(driver):
    driver.reset_puck(Cell(5, 5))
    errors = []
    for action in [Action.RIGHT] * 4 + [Action.DOWN] * 3 + [Action.LEFT] * 2 + [Action.UP]:
        outcome = driver.perform(action)
        errors.append(outcome.detail["placement_error_m"])
    assert driver.true_puck_cell()[0] == Cell(7, 3)
    assert max(errors) <= 0.005  # errors do not accumulate: each pick aims where the puck is seen


def test_blocked_moves_move_nothing(driver):
    for cell, action in [(Cell(0, 0), Action.LEFT), (Cell(0, 0), Action.DOWN), (Cell(14, 8), Action.RIGHT),
                         (Cell(14, 8), Action.UP), (Cell(7, 0), Action.DOWN), (Cell(7, 8), Action.UP)]:
        driver.reset_puck(cell)
        qpos, time = driver.data.qpos.copy(), driver.data.time
        outcome = driver.perform(action)
        assert outcome.blocked and not outcome.moved and outcome.cell == cell == driver.puck_cell
        assert "leaves the grid" in outcome.detail["reason"]
        np.testing.assert_array_equal(driver.data.qpos, qpos)
        assert driver.data.time == time


def test_executed_motion_stays_within_joint_limits(driver):
    limits = driver.limits
    positions, velocities = [], []
    scene = driver.scene

    def record(model, data):
        positions.append(data.qpos[scene.arm_qpos_adr].copy())
        velocities.append(data.qvel[scene.arm_dof_adr].copy())

    driver.reset_puck(Cell(0, 8))
    mujoco.set_mjcb_control(record)
    try:
        for action in (Action.RIGHT, Action.DOWN, Action.RIGHT, Action.UP):
            driver.perform(action)
    finally:
        mujoco.set_mjcb_control(None)
    positions, velocities = np.array(positions), np.array(velocities)
    assert len(positions) > 1000
    assert np.all(positions >= limits.lower) and np.all(positions <= limits.upper)
    # The servos track the jerk-limited plan: measured speed stays within the URDF limits
    # (5 % for tracking transients).
    assert np.all(np.abs(velocities) <= 1.05 * limits.velocity)


def test_observation_is_the_camera_frame_with_the_arm_removed(driver):
    driver.reset_puck(Cell(7, 4))
    before = driver.observe()
    h, w = driver.workspace.camera.height, driver.workspace.camera.width
    assert before.image.shape == (h, w, 3) and before.image.dtype == np.uint8
    np.testing.assert_array_equal(before.raw_image, driver.render("camera"))
    # Over the grid (what the learning side sees) the arm is in the camera's frame, not in the image.
    corners = np.array(driver.describe()["camera"]["grid_corners_px"])
    (u0, v0), (u1, v1) = np.floor(corners.min(axis=0)).astype(int), np.ceil(corners.max(axis=0)).astype(int)
    oracle = driver.render("without-robot")[v0:v1, u0:u1]
    arm = np.any(before.raw_image[v0:v1, u0:u1] != oracle, axis=2)
    left = np.any(before.image[v0:v1, u0:u1] != oracle, axis=2)
    assert arm.sum() > 5000
    assert left.sum() < 0.01 * arm.sum()
    driver.perform(Action.UP)
    after = driver.observe()
    assert after.stamp > before.stamp
    np.testing.assert_allclose(after.joint_state.select(driver.scene.arm_joints), driver.arm_positions())
    assert not np.array_equal(after.image, before.image)  # the puck moved


def test_bad_input_is_refused_with_a_clear_error(driver):
    with pytest.raises(CommandRefusedError, match="unknown action 'jump'"):
        driver.perform("jump")
    with pytest.raises(CommandRefusedError, match="off the 15 x 9 grid"):
        driver.reset_puck(Cell(15, 0))
    with pytest.raises(CommandRefusedError, match="expected a Cell"):
        driver.reset_puck((1, 2))
    with pytest.raises(ValueError, match="finite"):
        GripperCommand(float("nan"))
    with pytest.raises(MotionError, match="finite"):
        driver.planner.ik.solve([np.nan, 0.0, 0.0])
    with pytest.raises(ValueError, match="NaN"):
        JointTrajectory(driver.scene.arm_joints, [0.0, 0.1], np.full((2, 7), np.nan),
                        np.zeros((2, 7)), np.zeros((2, 7)))
    assert driver.state is Lifecycle.ACTIVE  # refusals are not faults


def _trajectory(q0, q1, duration, names):
    times = np.linspace(0.0, duration, 50)
    s = (times / duration)[:, None]
    positions = q0 + s * (q1 - q0)
    velocities = np.tile((q1 - q0) / duration, (50, 1))
    return JointTrajectory(names, times, positions, velocities, np.zeros_like(positions))


def test_joint_trajectories_are_checked_before_execution(driver):
    names = driver.scene.arm_joints
    q = driver.arm_positions()
    slow = _trajectory(q, q + 0.05, 1.0, names)
    driver.send_joint_trajectory(slow)
    np.testing.assert_allclose(driver.arm_positions(), q + 0.05, atol=2e-3)
    q = driver.arm_positions()
    wrist_flick = np.zeros(7)
    wrist_flick[6] = 0.5  # 0.5 rad in 0.05 s: 10 rad/s against a 4 rad/s limit
    with pytest.raises(CommandRefusedError, match="velocity"):
        driver.send_joint_trajectory(_trajectory(q, q + wrist_flick, 0.05, names))
    with pytest.raises(CommandRefusedError, match="starts"):
        driver.send_joint_trajectory(_trajectory(q + 0.3, q + 0.3, 1.0, names))
    with pytest.raises(CommandRefusedError, match="not the arm's joints"):
        driver.send_joint_trajectory(_trajectory(q, q, 1.0, tuple(reversed(names))))
    beyond = q.copy()
    beyond[0] = driver.limits.upper[0] + 0.1
    with pytest.raises(CommandRefusedError, match="right_s0"):
        driver.send_joint_trajectory(_trajectory(q, beyond, 5.0, names))
    assert driver.state is Lifecycle.ACTIVE


def test_human_demonstrator_moves_the_puck_in_view(driver):
    human = driver.human_demonstrator()
    human.start(Cell(3, 3))
    image = human.observe().image

    def skin_pixels(img):
        r, g, b = (img[..., i].astype(int) for i in range(3))
        return int(np.count_nonzero((r > 150) & (r - b > 40) & (g > 100)))

    assert skin_pixels(image) > 2000
    # One camera: while the human demonstrates, the robot's own images show them too.
    assert skin_pixels(driver.observe().image) > 2000
    outcome = human.move(Action.RIGHT)
    assert outcome.moved and outcome.cell == Cell(4, 3)
    assert driver.true_puck_cell()[0] == Cell(4, 3)
    blocked = human.move(Action.DOWN)
    assert blocked.moved and blocked.cell == Cell(4, 2)
    human.finish()
    assert skin_pixels(human.observe().image) == 0
    assert skin_pixels(driver.observe().image) == 0


def test_a_failed_motion_puts_the_driver_in_error():
    with MujocoSimDriver() as d:
        d.reset_puck(Cell(2, 2))
        s = d.scene
        d.data.qpos[s.puck_qpos_adr : s.puck_qpos_adr + 3] = [0.0, 3.0, -0.5]  # someone took the puck away
        mujoco.mj_forward(s.model, d.data)
        with pytest.raises(MotionError, match="the camera does not see the puck"):
            d.perform(Action.UP)
        assert d.state is Lifecycle.ERROR
        with pytest.raises(NotConnectedError, match="error"):
            d.observe()
        d.stop()  # stopping is always allowed
    assert d.state is Lifecycle.CLOSED
    with pytest.raises(NotConnectedError, match="closed"):
        d.perform(Action.UP)


def test_closed_or_unconnected_driver_refuses_everything():
    d = MujocoSimDriver()
    with pytest.raises(NotConnectedError, match="configured"):
        d.observe()
    d.close()
    with pytest.raises(NotConnectedError, match="closed"):
        d.reset_puck(Cell(0, 0))
    with pytest.raises(NotConnectedError):
        d.connect()


def test_kinematic_mode_places_the_puck_without_moving_the_arm():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as d:
        d.reset_puck(Cell(6, 6))
        arm = d.arm_positions()
        outcome = d.perform(Action.LEFT)
        assert outcome.cell == Cell(5, 6) and outcome.detail["motion"] == "kinematic"
        assert d.true_puck_cell() == (Cell(5, 6), pytest.approx(0.0, abs=1e-9))
        np.testing.assert_array_equal(d.arm_positions(), arm)
        assert d.perform(Action.UP).cell == Cell(5, 7)


def test_unknown_motion_mode_is_refused():
    with pytest.raises(ValueError, match="unknown motion mode 'teleport'"):
        SimConfig(motion="teleport")



def test_the_sims_truth_of_its_room_changes_says_when_the_room_changed():
    from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig

    with MujocoSimDriver(SimConfig(perturbation="light-step=0.8:4")) as driver:
        # frames 0 and 1: the robot's two looks at connect that measure its puck (puck_size.SURVEY_SIGHTINGS)
        assert driver.true_room_change()["changed"] is False and driver.true_room_change()["frames"] == 2
        driver.observe()
        driver.observe()
        assert driver.true_room_change()["changed"] is False  # frames 2 and 3: not yet
        driver.observe()
        truth = driver.true_room_change()
        assert truth["changed"] is True and truth["light_factor"] == 0.8 and truth["frames"] == 5
    with MujocoSimDriver(SimConfig(perturbation="light=0.8", motion="kinematic")) as driver:
        assert driver.true_room_change() is None  # a static change: nothing changes during the run
