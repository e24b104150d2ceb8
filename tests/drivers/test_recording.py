"""The robot's side of a Rerun recording (core/recording/), read back with Rerun's own reader:
the file's lifecycle, the joint transforms against Rerun's URDF code, and what the simulation
and a Zenoh bridge log while they observe and act."""

from pathlib import Path

import cv2
import numpy as np
import pytest
import rerun as rr
from rerun.urdf import UrdfTree

from lfp_baxter.core import recording as rec
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver
from lfp_baxter.core.recording import (
    RecordingError,
    RecordingFile,
    RobotRecorder,
    UrdfJointModel,
    check_recording_path,
    joint_transforms,
    read_rows,
    summarise_recording,
)
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge
from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.robots.description import load_robot
from lfp_baxter.robots.viewer_urdf import viewer_urdf_path


def _batch(component) -> list:
    return component.pa_array.to_pylist()[0]


def test_joint_transforms_equal_reruns_own_urdf_code():
    tree = UrdfTree.from_file_path(viewer_urdf_path(load_robot()))
    moving = [j for j in tree.joints() if j.joint_type != "fixed"]
    assert len(moving) == 19  # head pan, 7 per arm, 2 fingers per gripper
    values = np.linspace(-1.3, 1.9, 5 * len(moving)).reshape(5, len(moving))  # every joint, all at once
    translations, quaternions = joint_transforms([UrdfJointModel.from_rerun(j) for j in moving], values)
    for i, joint in enumerate(moving):
        for k in range(len(values)):
            expected = joint.compute_transform(float(values[k, i]), clamp=False)
            assert np.allclose(translations[k, i], _batch(expected.translation), atol=1e-6), joint.name
            q = np.array(_batch(expected.quaternion))
            assert min(np.abs(quaternions[k, i] - q).max(), np.abs(quaternions[k, i] + q).max()) < 1e-6, joint.name


def test_a_path_that_cannot_be_written_is_refused_with_the_reason(tmp_path):
    with pytest.raises(RecordingError, match="must end in .rrd"):
        check_recording_path(tmp_path / "run.txt")
    (tmp_path / "folder.rrd").mkdir()
    with pytest.raises(RecordingError, match="is a folder"):
        check_recording_path(tmp_path / "folder.rrd")
    (tmp_path / "file").write_text("x")
    with pytest.raises(RecordingError, match="cannot write the recording"):
        check_recording_path(tmp_path / "file" / "run.rrd")
    assert check_recording_path(tmp_path / "new" / "run.rrd") == tmp_path / "new" / "run.rrd"


def test_the_file_appears_whole_when_closed_and_rows_carry_the_timelines(tmp_path):
    path = tmp_path / "run.rrd"
    with RecordingFile(path, name="unit") as recording:
        assert recording.partial.exists() and not path.exists()  # written aside until closed
        recorder = RobotRecorder(recording, motion_rate_hz=10.0)
        recording.set_step(4, trajectory=2)
        names = ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2", "head_pan")
        positions = np.linspace(-0.5, 0.5, 3 * len(names)).reshape(3, len(names))
        recorder.log_setup(viewer_urdf_path(load_robot()))
        recorder.log_motion(names, np.array([1.0, 1.1, 1.2]), positions)
    assert path.exists() and not recording.partial.exists()
    assert [r.recording_id for r in rr.chunk.RrdReader(path).recordings()] == [recording.stream.get_recording_id()]
    arm = read_rows(path, rec.ARM_JOINTS)
    assert [r["sim_time"] for r in arm] == pytest.approx([1.0, 1.1, 1.2])
    assert all(r["step"] == 4 and r["trajectory"] == 2 for r in arm)
    assert np.allclose([r["Scalars:scalars"] for r in arm], positions[:, :7])  # the arm's 7, in order
    transforms = read_rows(path, rec.JOINTS)
    assert len(transforms) == 3 * len(names)  # every joint at every time, named by its frames
    assert {r["Transform3D:child_frame"][0] for r in transforms} >= {"right_upper_shoulder", "head"}
    assert "/world/baxter/visual_geometries/right_lower_forearm/visual_0" in summarise_recording(path)


def test_what_the_robot_checked_of_its_room_is_on_the_timeline(tmp_path):
    from lfp_baxter.core.types import JointState, Observation, ViewCheck

    path = tmp_path / "room.rrd"
    with RecordingFile(path, name="unit") as recording:
        recorder = RobotRecorder(recording)
        for step, (residual, light, corrections) in enumerate([
                (0.2, (1.0, 1.0, 1.0), ()),
                (3.1, (0.8, 0.82, 0.85), ({"kind": "camera-pose", "moved_m": 0.004, "turned_deg": 0.5},))]):
            recording.set_step(step, 0)
            recorder.log_observation(Observation(np.zeros((4, 4, 3), np.uint8), float(step),
                                                 JointState((), [], [], float(step)),
                                                 check=ViewCheck(residual, light, corrections)))
    residuals = read_rows(path, rec.CAMERA_RESIDUAL)
    assert [r["step"] for r in residuals] == [0, 1]
    assert np.allclose([r["Scalars:scalars"] for r in residuals], [[0.2], [3.1]])
    assert np.allclose(read_rows(path, rec.LIGHT)[1]["Scalars:scalars"], [0.8, 0.82, 0.85])
    (room,) = [r for r in read_rows(path, rec.ROOM_LOG) if r.get("TextLog:text")]
    assert room["step"] == 1 and room["TextLog:text"][0] == "camera-pose: moved_m 0.004, turned_deg 0.5"


@pytest.fixture(scope="module")
def recorded_sim(tmp_path_factory):
    """A sim driver that reset the puck, observed, moved it with the arm and observed again, recorded."""
    path = tmp_path_factory.mktemp("rec") / "sim.rrd"
    with RecordingFile(path) as recording, MujocoSimDriver() as driver:
        driver.attach_recorder(RobotRecorder(recording))
        recording.set_step(0, 0)
        driver.reset_puck(Cell(7, 4))
        before = driver.observe()
        t0 = driver.data.time
        outcome = driver.perform(Action.UP)
        t1 = driver.data.time
        recording.set_step(1, 0)
        after = driver.observe()
        truth = driver.true_puck_cell()[0]
        calibration = driver.calibration
    return path, before, after, outcome, (t0, t1), truth, calibration


def _jpeg_rows(path, entity):
    rows = [r for r in read_rows(path, entity) if r.get("EncodedImage:blob")]
    return [(r, cv2.imdecode(np.frombuffer(bytes(r["EncodedImage:blob"][0]), np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1])
            for r in rows]


def test_the_sim_records_its_frames_arm_removal_motion_and_the_true_puck(recorded_sim):
    path, before, after, outcome, (t0, t1), truth, calibration = recorded_sim
    frames = _jpeg_rows(path, rec.CAMERA)
    removed = _jpeg_rows(path, rec.ARM_REMOVED)
    assert [r["step"] for r, _ in frames] == [r["step"] for r, _ in removed] == [0, 1]
    for (row, image), observation in zip(removed, (before, after)):
        assert row["sim_time"] == pytest.approx(observation.stamp)
        assert np.abs(image.astype(float) - observation.image).mean() < 2.0  # JPEG of the very frame
    for (_, image), observation in zip(frames, (before, after)):
        assert np.abs(image.astype(float) - observation.raw_image).mean() < 2.0
    # The arm's motion: sampled at 15 Hz of simulated time while it follows its trajectory.
    motion = [r for r in read_rows(path, rec.ARM_JOINTS) if t0 < r["sim_time"] < t1 - 1e-9]
    moving_s = sum(attempt["trajectory_s"] for attempt in outcome.detail["attempts"])
    assert len(motion) == pytest.approx(moving_s * 15, abs=3)
    assert all(r["step"] == 0 for r in motion)
    spread = np.ptp([r["Scalars:scalars"] for r in motion], axis=0)
    assert spread.max() > 0.1  # the arm really moved
    last = read_rows(path, rec.ARM_JOINTS)[-1]
    assert np.allclose(last["Scalars:scalars"], after.joint_state.select(rec.RIGHT_ARM))
    texts = [r["TextLog:text"][0] for r in read_rows(path, f"{rec.ROBOT_LOG}/puck_true_cell")]
    assert texts[-1] == f"puck's true cell {truth}" and truth == outcome.cell == Cell(7, 5)
    assert any("up: moved" in r["TextLog:text"][0] for r in read_rows(path, rec.ROBOT_LOG) if r.get("TextLog:text"))


def test_the_camera_is_logged_with_its_calibrated_pose_and_intrinsics(recorded_sim):
    path, *_, calibration = recorded_sim
    static = [r for r in read_rows(path, rec.CAMERA) if "Pinhole:image_from_camera" in r]
    assert len(static) == 1
    pinhole = static[0]
    # Rerun stores the projection column-major.
    assert np.allclose(np.reshape(pinhole["Pinhole:image_from_camera"][0], (3, 3)).T, calibration.info.K)
    assert pinhole["Pinhole:resolution"][0] == [calibration.info.width, calibration.info.height]
    assert np.allclose(pinhole["Transform3D:translation"][0], calibration.pose.position)
    assert np.allclose(np.reshape(pinhole["Transform3D:mat3x3"][0], (3, 3)).T, calibration.pose.rotation_base_from_optical,
                       atol=1e-6)


def test_a_bridge_records_what_it_serves_and_the_remote_client_what_it_saw(tmp_path):
    port = free_port()
    served = tmp_path / "bridge.rrd"
    # Paced at 2x real time, so the 50 Hz state stream samples the motion as a robot's would.
    proc = start_bridge(port, "recorded", "--record", str(served), "--realtime-factor", "2")
    try:
        with RecordingFile(tmp_path / "client.rrd") as recording, \
                open_driver(f"zenoh://127.0.0.1:{port}/recorded") as remote:
            remote.attach_recorder(RobotRecorder(recording))
            recording.set_step(0, 0)
            remote.reset_puck(Cell(3, 3))
            remote.observe()
            outcome = remote.perform(Action.RIGHT)
    finally:
        stop_bridge(proc)  # SIGTERM: the bridge closes and moves its recording into place
    assert outcome.cell == Cell(4, 3)
    bridge_frames = _jpeg_rows(served, rec.CAMERA)
    assert len(bridge_frames) >= 1 and bridge_frames[0][1].shape == (480, 640, 3)
    bridge_motion = read_rows(served, rec.ARM_JOINTS)
    client_motion = read_rows(tmp_path / "client.rrd", rec.ARM_JOINTS)
    assert len(bridge_motion) > 20 and len(client_motion) > 10  # both saw the arm move (15 Hz, 2.2 s)
    # The client's states are the bridge's, streamed: the same clock, the same arm.
    span = (bridge_motion[0]["sim_time"], bridge_motion[-1]["sim_time"])
    inside = [r for r in client_motion if span[0] <= r["sim_time"] <= span[1]]
    assert len(inside) >= 0.8 * len(client_motion)
    log = [r["TextLog:text"][0] for r in read_rows(served, rec.ROBOT_LOG) if r.get("TextLog:text")]
    # One pick_place message per grid action (protocol v2): its three segments run as one unit.
    assert sum("executing pick_place" in line for line in log) == 1
    assert not any("executing trajectory" in line for line in log)


def test_a_killed_run_leaves_a_partial_recording_that_reads_up_to_the_kill(tmp_path):
    import subprocess
    import sys

    path = tmp_path / "killed.rrd"
    child = subprocess.Popen([sys.executable, "-c", (
        "import sys, time, rerun as rr\n"
        "from lfp_baxter.core.recording import RecordingFile\n"
        f"r = RecordingFile({str(path)!r})\n"
        "for i in range(300):\n"
        "    r.set_step(i); r.stream.log('x', rr.Scalars(float(i)))\n"
        "r.stream.flush()\n"
        "print('flushed', flush=True)\n"
        "time.sleep(60)\n")], stdout=subprocess.PIPE, text=True, cwd=str(Path(__file__).resolve().parents[2]))
    try:
        assert child.stdout.readline().strip() == "flushed"
    finally:
        child.kill()  # as a power cut would: no close, no rename
        child.wait()
    assert not path.exists()
    with pytest.warns(Warning, match="no footer"):  # never finished, yet readable by a whole-file scan
        rows = read_rows(path.with_name("killed.rrd.partial"), "x")
    assert [r["step"] for r in rows] == list(range(300))


def test_a_failed_action_is_in_the_recording(tmp_path):
    import mujoco

    from lfp_baxter.core.errors import MotionError

    path = tmp_path / "failed.rrd"
    with RecordingFile(path) as recording, MujocoSimDriver() as driver:
        driver.attach_recorder(RobotRecorder(recording))
        driver.reset_puck(Cell(7, 4))
        adr = driver.scene.puck_qpos_adr
        driver.data.qpos[adr : adr + 3] = [0.0, 3.0, -0.5]  # someone took the puck away: nothing to pick
        mujoco.mj_forward(driver.scene.model, driver.data)
        with pytest.raises(MotionError):
            driver.perform(Action.UP)
    log = [r["TextLog:text"][0] for r in read_rows(path, rec.ROBOT_LOG) if r.get("TextLog:text")]
    assert any(line.startswith("up failed: MotionError: up: the camera does not see the puck") for line in log)
