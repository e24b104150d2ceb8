"""The simulated table-top world: a robot of the catalogue (Baxter by default), the table with its
15 x 9 grid, the puck, the overhead camera, lights tuned so the puck reads dark, and the human
demonstrator's arm.

Everything is built with ``mujoco.MjSpec`` from the robot's workspace file and its URDF at its
``[base]`` (``lfp_baxter.robots.robot_model.placed_spec``); nothing is hand-written MJCF. World
frame = the workspace's. The robot's servos, held joints and gripper come from its description.

Geom groups (used to choose what a render shows):
  0 table, grid, puck, floor · 1 robot (URDF visuals) · 2 human arm
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lfp_baxter.robots import robot_model
from lfp_baxter.robots.description import RobotDescription, load_robot
from lfp_baxter.robots.human_arm import SEGMENTS
from lfp_baxter.robots.workspace import Workspace

GROUP_WORLD, GROUP_ROBOT, GROUP_HUMAN = 0, 1, 2

CAMERA = "overhead"
PUCK = "puck"
GRASP_WELD = "grasp_weld"
HUMAN_BODY = "human_{}"
SERVO = "{}_servo"  # the position actuator of a joint

_DAMPING_RATIO = 1.0  # every servo critically damped
PHYSICS_TIMESTEP = 0.004
TOP_LIGHT_ABOVE_TABLE_M = 2.03  # the overhead light, on the reference table (times Workspace.scale)


@dataclass(frozen=True)
class Scene:
    model: mujoco.MjModel
    workspace: Workspace
    robot: RobotDescription
    arm_joints: tuple[str, ...]
    arm_qpos_adr: np.ndarray
    arm_dof_adr: np.ndarray
    arm_actuators: np.ndarray
    held_qpos_adr: np.ndarray  # [held]'s joints, in its order
    held_actuators: np.ndarray
    gripper_actuators: np.ndarray  # one per actuated finger joint
    puck_body: int
    puck_qpos_adr: int
    puck_dof_adr: int
    gripper_body: int  # the IK frame's body: the grasp weld holds the puck to it
    grasp_weld: int
    camera: int
    human_mocap: dict[str, int]


def _add_table(spec: mujoco.MjSpec, ws: Workspace) -> None:
    world = spec.worldbody
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1],
                   pos=[0, 0, ws.floor_z], rgba=[0.5, 0.5, 0.52, 1], group=GROUP_WORLD)
    half = ws.table_thickness / 2.0
    world.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[ws.table_size_xy[0] / 2, ws.table_size_xy[1] / 2, half],
        pos=[*ws.table_centre_xy, ws.table_top_z - half], rgba=ws.table_rgba,
        friction=[0.8, 0.005, 0.0001], group=GROUP_WORLD,
    )
    # Grid lines: thin painted strips just above the table, never in contact with anything.
    grid, cs, lw = ws.grid, ws.cell_size, ws.line_width
    width, height = grid.columns * cs, grid.rows * cs
    z = ws.table_top_z + ws.line_thickness / 2
    centre = ws.grid_centre_xy
    for i in range(grid.columns + 1):  # lines between columns: run along the rows axis (base x)
        offset = (i - grid.columns / 2.0) * cs
        pos = centre + offset * ws.column_axis
        world.add_geom(name=f"grid_col_line_{i}", type=mujoco.mjtGeom.mjGEOM_BOX,
                       size=[height / 2 + lw / 2, lw / 2, ws.line_thickness / 2], pos=[*pos, z],
                       rgba=ws.line_rgba, contype=0, conaffinity=0, group=GROUP_WORLD)
    for j in range(grid.rows + 1):  # lines between rows: run along the columns axis (base y)
        offset = (j - grid.rows / 2.0) * cs
        pos = centre + offset * ws.row_axis
        world.add_geom(name=f"grid_row_line_{j}", type=mujoco.mjtGeom.mjGEOM_BOX,
                       size=[lw / 2, width / 2 + lw / 2, ws.line_thickness / 2], pos=[*pos, z],
                       rgba=ws.line_rgba, contype=0, conaffinity=0, group=GROUP_WORLD)


def _add_puck(spec: mujoco.MjSpec, ws: Workspace) -> None:
    from lfp_baxter.core.grid import Cell

    body = spec.worldbody.add_body(name=PUCK, pos=ws.puck_rest_position(Cell(0, 0)))
    body.add_freejoint(name="puck_free")
    body.add_geom(name="puck", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[ws.puck_diameter / 2, ws.puck_height / 2, 0], mass=ws.puck_mass,
                  rgba=ws.puck_rgba, friction=[0.8, 0.005, 0.0001], condim=4, group=GROUP_WORLD)


def _add_camera_and_lights(spec: mujoco.MjSpec, ws: Workspace) -> None:
    cam = ws.camera
    camera = spec.worldbody.add_camera(name=CAMERA, pos=cam.position, fovy=cam.fovy_deg)
    camera.alt.type = mujoco.mjtOrientation.mjORIENTATION_XYAXES
    camera.alt.xyaxes = cam.xyaxes
    # A dim headlight without specular highlights keeps the black puck dark (a bright one turns
    # it mid-grey); one light from above gives the scene its shading. No shadows: they cost
    # 5-10x on a software renderer and would move with the arm.
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.35, 0.35, 0.35]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]
    # The light's height sets how its spot dims toward the grid's edges: scaled with the table
    # (on Baxter's, 2.03 m above the top: z = 2.0, the same to the renderer's float precision).
    top = ws.table_top_z + TOP_LIGHT_ABOVE_TABLE_M * ws.scale
    spec.worldbody.add_light(name="top", pos=[*ws.grid_centre_xy, top], dir=[0, 0, -1],
                             diffuse=[0.45, 0.45, 0.45], specular=[0, 0, 0], castshadow=False)
    spec.visual.quality.shadowsize = 0
    spec.visual.quality.offsamples = 0
    spec.visual.global_.offwidth = max(cam.width, 640)
    spec.visual.global_.offheight = max(cam.height, 480)


def _add_human(spec: mujoco.MjSpec, ws: Workspace) -> None:
    h = ws.human
    lengths = {"upper_arm": h["upper_arm_m"], "forearm": h["forearm_m"], "hand": h["hand_m"]}
    for segment in SEGMENTS:
        body = spec.worldbody.add_body(name=HUMAN_BODY.format(segment), mocap=True,
                                       pos=[2.0, 0.0, -0.5])  # parked out of view
        radius = h["radius_m"] * (0.7 if segment == "hand" else 1.0)
        if segment == "hand":
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[radius * 1.2, radius * 0.45, lengths[segment] / 2],
                          rgba=h["rgba"], contype=0, conaffinity=0, group=GROUP_HUMAN)
        else:
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[radius, lengths[segment] / 2, 0],
                          rgba=h["rgba"], contype=0, conaffinity=0, group=GROUP_HUMAN)


def _add_actuators(spec: mujoco.MjSpec, robot: RobotDescription) -> None:
    """Position servos: the arm's, the held joints', then the gripper's (the order of the ctrl vector)."""
    gains = [*zip(robot.arm_joints, robot.servo_kp), *zip(robot.held_joints, robot.held_servo_kp),
             *((joint, robot.gripper_kp) for joint in robot.gripper_joints)]
    names = {j.name for j in spec.joints}
    for joint, kp in gains:
        if joint not in names:
            raise ValueError(f"{robot.robot_file}: joint {joint!r} is not in the URDF {robot.urdf}")
        act = spec.add_actuator(name=SERVO.format(joint), target=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=kp, dampratio=_DAMPING_RATIO)


def build_spec(workspace: Workspace | None = None, edit=None,
               robot: RobotDescription | None = None) -> tuple[mujoco.MjSpec, Workspace]:
    """The scene's spec with ``robot`` (default: Baxter) in ``workspace`` (default: the robot's);
    ``edit(spec, workspace)``, if given, changes it last (a perturbed world:
    ``drivers/mujoco_sim/perturbations.py``)."""
    robot = robot or load_robot()
    ws = workspace or robot.workspace()
    spec = robot_model.placed_spec(robot)
    spec.option.timestep = PHYSICS_TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for body in spec.bodies:
        if body.name and body.name != "world":
            body.gravcomp = 1.0  # the robots' controllers compensate gravity; so does the sim
    for joint in spec.joints:
        joint.armature = max(joint.armature, 0.05)
        joint.damping[0] = max(joint.damping[0], 0.5)
    _add_table(spec, ws)
    _add_puck(spec, ws)
    _add_camera_and_lights(spec, ws)
    _add_human(spec, ws)
    _add_actuators(spec, robot)
    if robot.ik_frame not in {b.name for b in spec.bodies}:
        raise ValueError(f"{robot.robot_file}: ik.frame {robot.ik_frame!r} is no link of the URDF {robot.urdf}")
    spec.add_equality(name=GRASP_WELD, type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                      name1=robot.ik_frame, name2=PUCK, active=False)
    if edit is not None:
        edit(spec, ws)
    return spec, ws


def build_scene(workspace: Workspace | None = None, edit=None, robot: RobotDescription | None = None) -> Scene:
    robot = robot or load_robot()
    spec, ws = build_spec(workspace, edit, robot)
    model = spec.compile()
    arm, held = robot.arm_joints, tuple(robot.held_joints)
    actuators = lambda joints: np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, SERVO.format(j))  # noqa: E731
                                         for j in joints], dtype=int)
    puck_joint = model.body(PUCK).jntadr[0]
    return Scene(
        model=model,
        workspace=ws,
        robot=robot,
        arm_joints=arm,
        arm_qpos_adr=np.array([model.joint(j).qposadr[0] for j in arm]),
        arm_dof_adr=np.array([model.joint(j).dofadr[0] for j in arm]),
        arm_actuators=actuators(arm),
        held_qpos_adr=np.array([model.joint(j).qposadr[0] for j in held], dtype=int),
        held_actuators=actuators(held),
        gripper_actuators=actuators(robot.gripper_joints),
        puck_body=model.body(PUCK).id,
        puck_qpos_adr=int(model.jnt_qposadr[puck_joint]),
        puck_dof_adr=int(model.jnt_dofadr[puck_joint]),
        gripper_body=model.body(robot.ik_frame).id,
        grasp_weld=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, GRASP_WELD),
        camera=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA),
        human_mocap={s: int(model.body_mocapid[model.body(HUMAN_BODY.format(s)).id]) for s in SEGMENTS},
    )
