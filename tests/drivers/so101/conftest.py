import pytest

from lfp_baxter.drivers.so101.stand_in.plant import FirstOrderPlant
from lfp_baxter.drivers.so101.stand_in.server import ServoBusStandIn
from lfp_baxter.drivers.so101.sts3215 import SO101_SERVO_IDS


@pytest.fixture
def plant():
    return FirstOrderPlant(dict.fromkeys(SO101_SERVO_IDS.values(), 2048))


@pytest.fixture
def stand_in(plant):
    with ServoBusStandIn(SO101_SERVO_IDS.values(), plant) as running:
        yield running
