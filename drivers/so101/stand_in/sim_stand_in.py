"""The SO-101 stand-in backed by the sim: a servo bus on a pty whose servos are MuJoCo's.

``start_sim_stand_in()`` opens a ``MujocoHardware`` of the SO-101 (its own table,
robots/so101/workspace.toml), puts a ``SimServoPlant`` over its physics behind a
``ServoBusStandIn`` (each servo's memory given the stand-in's Homing_Offset), and starts it. What
``So101Hardware`` needs from it: ``port`` (the pty), ``calibration`` (the stand-in's, as a perfect
recording would find it; ``write_calibration`` writes it to a file) and ``camera()`` (the sim's
frames, in-process). ``So101StandInHardware`` is ``So101Hardware`` plus the sim's
``reset_puck`` and ``empty_scene``: what the evaluation and the conformance kit use where a
person would place the puck and clear the table.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from lfp_baxter.core.types import EmptyScene
from lfp_baxter.drivers.mujoco_sim.driver import SimConfig, robot_workspace, sim_hardware
from lfp_baxter.drivers.mujoco_sim.hardware import MujocoHardware
from lfp_baxter.drivers.so101.calibration import ArmCalibration, write_calibration
from lfp_baxter.drivers.so101.hardware import So101Hardware
from lfp_baxter.drivers.so101.stand_in.server import ServoBusStandIn
from lfp_baxter.drivers.so101.stand_in.sim_camera import SimCamera
from lfp_baxter.drivers.so101.stand_in.sim_plant import HOMING_OFFSETS, SimServoPlant, stand_in_calibration

__all__ = ["SimStandIn", "So101StandInHardware", "start_sim_stand_in"]


class SimStandIn:
    """A started stand-in over ``sim``; ``close()`` stops the bus and closes the sim."""

    def __init__(self, sim: MujocoHardware) -> None:
        self.sim = sim
        sim.open()
        self.plant = SimServoPlant(sim)
        self.bus = ServoBusStandIn(plant=self.plant)
        for servo_id, memory in self.bus.model.memories.items():
            shaft = memory.get("Present_Position") + memory.get("Homing_Offset")
            memory.set("Homing_Offset", HOMING_OFFSETS[servo_id])
            memory.show_shaft(shaft, 0, 0)
            memory.set("Goal_Position", memory.get("Present_Position"))
        self.calibration: ArmCalibration = stand_in_calibration(sim)
        self.bus.start()

    @property
    def port(self) -> str:
        return self.bus.port

    def camera(self) -> SimCamera:
        return SimCamera(self.sim)

    def write_calibration(self, path: str | Path) -> Path:
        return write_calibration(path, self.calibration)

    def close(self) -> None:
        self.bus.close()
        self.sim.close()

    def __enter__(self) -> SimStandIn:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def start_sim_stand_in(perturbation=None) -> SimStandIn:
    """A started stand-in over a new simulated SO-101 in its nominal world."""
    config = SimConfig(robot="so101")
    return SimStandIn(sim_hardware(config, robot_workspace(config), perturbation))


class So101StandInHardware(So101Hardware):
    """``So101Hardware`` on ``stand_in``'s bus (its calibration, its camera unless ``camera`` is
    given), with the sim's ``reset_puck`` and ``empty_scene``: the puck and the arm placed by the
    sim, its servos holding the arm there (as a person would place them)."""

    def __init__(self, stand_in: SimStandIn, calibration: ArmCalibration | None = None, camera=None,
                 **options) -> None:
        super().__init__(stand_in.port, calibration or stand_in.calibration, camera or stand_in.camera(), **options)
        self.stand_in = stand_in

    def describe(self) -> dict:
        return {**super().describe(), "stand_in": "sim"}

    def reset_puck(self, cell, arm_position: np.ndarray | None = None) -> None:
        self.stand_in.sim.reset_puck(cell, arm_position)  # the sim's servos hold the arm where it was put
        self.stand_in.plant.resynchronise()

    def empty_scene(self) -> EmptyScene:
        scene = self.stand_in.sim.empty_scene()
        self.stand_in.plant.resynchronise()
        return scene

    def close(self) -> None:
        try:
            super().close()
        finally:
            self.stand_in.close()
