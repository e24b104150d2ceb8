import pytest

from lfp_baxter.drivers.so101.stand_in.plant import FirstOrderPlant
from lfp_baxter.drivers.so101.sts3215 import MAX_SPEED_TICKS_PER_S


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


def test_a_servo_runs_at_its_speed_limit_then_settles_on_its_goal():
    clock = Clock()
    plant = FirstOrderPlant({1: 0}, clock=clock)
    plant.torque(1, True)
    plant.set_goals({1: 3000})
    clock.now = 0.5
    ticks, speed, load = plant.present()[1]
    assert ticks == pytest.approx(0.5 * MAX_SPEED_TICKS_PER_S, abs=1)
    assert speed == round(MAX_SPEED_TICKS_PER_S) and load == 0
    clock.now = 2.0
    assert plant.present()[1] == (3000, 0, 0)


def test_the_motion_does_not_depend_on_how_often_it_is_read():
    clocks, plants = [Clock(), Clock()], []
    for clock in clocks:
        plant = FirstOrderPlant({1: 100, 2: 4000}, clock=clock)
        for servo in (1, 2):
            plant.torque(servo, True)
        plant.set_goals({1: 2000, 2: 3900})
        plants.append(plant)
    for step in range(1, 41):
        clocks[0].now = step * 0.01
        plants[0].present()
    clocks[1].now = 0.4
    assert plants[0].present() == plants[1].present()


def test_a_servo_with_torque_off_stays_where_it_is():
    clock = Clock()
    plant = FirstOrderPlant({1: 1000}, clock=clock)
    plant.set_goals({1: 3000})
    clock.now = 1.0
    assert plant.present()[1] == (1000, 0, 0)
    plant.torque(1, True)
    clock.now = 1.05
    assert plant.present()[1][0] > 1100
    plant.torque(1, False)
    held = plant.present()[1][0]
    clock.now = 3.0
    assert plant.present()[1] == (held, 0, 0)


def test_an_unknown_servo_and_a_bad_speed_are_refused():
    plant = FirstOrderPlant({1: 0})
    with pytest.raises(KeyError, match="no servo 7"):
        plant.set_goals({7: 10})
    with pytest.raises(ValueError, match="positive"):
        FirstOrderPlant({1: 0}, speed_ticks_per_s=0)
