"""The camera model's intrinsics and the ROS camera_info YAML format."""

import numpy as np
import pytest
import yaml

from lfp_baxter.calibration.camera.camera_info import (
    CameraInfo,
    CameraInfoError,
    read_camera_info,
    write_camera_info,
)

# As camera_calibration_parsers writes it (values of a typical 640 x 480 webcam).
ROS_YAML = """\
image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [520.5, 0.0, 319.2, 0.0, 521.3, 241.7, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.12, -0.25, 0.001, -0.002, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [515.0, 0.0, 318.0, 0.0, 0.0, 517.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
"""


def test_reads_the_ros_format_row_major():
    info = CameraInfo.from_yaml(ROS_YAML)
    assert (info.width, info.height, info.camera_name) == (640, 480, "narrow_stereo")
    assert info.K[0, 2] == 319.2 and info.K[1, 1] == 521.3 and info.K[1, 2] == 241.7
    assert info.D.tolist() == [0.12, -0.25, 0.001, -0.002, 0.0] and info.is_distorted
    assert info.P[0, 0] == 515.0 and info.P.shape == (3, 4)


def test_round_trip_through_a_file_keeps_every_value(tmp_path):
    info = CameraInfo.from_yaml(ROS_YAML)
    path = write_camera_info(tmp_path / "cam" / "overhead.yaml", info)
    again = read_camera_info(path)
    for name in ("K", "D", "R", "P"):
        assert np.array_equal(getattr(again, name), getattr(info, name)), name
    assert (again.width, again.height, again.distortion_model) == (640, 480, "plumb_bob")
    data = yaml.safe_load(path.read_text())
    assert data["camera_matrix"] == {"rows": 3, "cols": 3, "data": info.K.ravel().tolist()}
    assert [p.name for p in path.parent.iterdir()] == ["overhead.yaml"]  # no temporary left behind


def test_p_defaults_to_k_with_a_zero_column():
    info = CameraInfo(width=64, height=48, K=[[50, 0, 31.5], [0, 50, 23.5], [0, 0, 1]])
    assert np.array_equal(info.P[:, :3], info.K) and not info.P[:, 3].any() and not info.is_distorted


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.pop("camera_matrix"), "missing camera_matrix"),
    (lambda d: d["camera_matrix"].update(data=[1.0] * 8), "3 x 3 needs 9 values, got 8"),
    (lambda d: d["distortion_coefficients"].update(cols=4, data=[0.0] * 4), "plumb_bob needs 5"),
    (lambda d: d.update(distortion_model="fisheye9"), "unknown distortion model"),
    (lambda d: d["camera_matrix"].update(data=[-5.0, 0, 1, 0, 5.0, 1, 0, 0, 1]), "positive focal lengths"),
    (lambda d: d.update(image_width=0), "image size must be positive"),
    (lambda d: d["camera_matrix"].update(data=["a"] * 9), "data must be numbers"),
])
def test_bad_camera_info_names_the_problem(edit, message):
    data = yaml.safe_load(ROS_YAML)
    edit(data)
    with pytest.raises(CameraInfoError, match=message):
        CameraInfo.from_yaml(yaml.safe_dump(data), source="cam.yaml")


def test_unreadable_or_non_yaml_files_are_refused(tmp_path):
    with pytest.raises(CameraInfoError, match="cannot read"):
        read_camera_info(tmp_path / "missing.yaml")
    (tmp_path / "bad.yaml").write_text("image_width: [1, 2\n")
    with pytest.raises(CameraInfoError, match="not YAML"):
        read_camera_info(tmp_path / "bad.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(CameraInfoError, match="expected a mapping"):
        read_camera_info(tmp_path / "list.yaml")
