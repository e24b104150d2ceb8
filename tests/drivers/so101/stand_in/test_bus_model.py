from lfp_baxter.drivers.so101.stand_in.bus_model import ServoBusModel
from lfp_baxter.drivers.so101.stand_in.plant import FirstOrderPlant
from lfp_baxter.drivers.so101.stand_in.protocol import Instruction, Packet, PacketReader, status_packet
from lfp_baxter.drivers.so101.sts3215 import BROADCAST_ID


def _model(ids=(1, 2, 3)):
    clock = [0.0]
    model = ServoBusModel(FirstOrderPlant(dict.fromkeys(ids, 2048), clock=lambda: clock[0]), ids, lambda: clock[0])
    return model, clock


def _replies(data: bytes) -> list[Packet]:
    return PacketReader().feed(data)


def test_a_sync_write_is_not_answered_and_a_sync_read_answers_in_the_list_order():
    model, clock = _model()
    assert model.answer(Packet(BROADCAST_ID, Instruction.WRITE, bytes([40, 1]))) == b""
    goals = bytes([1, 0x00, 0x04, 3, 0x00, 0x0C])  # servo 1 to 1024, servo 3 to 3072
    assert model.answer(Packet(BROADCAST_ID, Instruction.SYNC_WRITE, bytes([42, 2]) + goals)) == b""
    clock[0] = 2.0
    replies = _replies(model.answer(Packet(BROADCAST_ID, Instruction.SYNC_READ, bytes([56, 2, 3, 2, 1]))))
    assert [(r.servo_id, r.code, int.from_bytes(r.params, "little")) for r in replies] == [
        (3, 0, 3072), (2, 0, 2048), (1, 0, 1024)]


def test_a_broadcast_ping_is_answered_by_every_servo():
    model, _ = _model()
    assert [r.servo_id for r in _replies(model.answer(Packet(BROADCAST_ID, Instruction.PING, b"")))] == [1, 2, 3]


def test_packets_a_servo_cannot_carry_out_get_no_answer():
    model, _ = _model()
    assert model.answer(Packet(9, Instruction.PING, b"")) == b""  # no such servo
    assert model.answer(Packet(1, 0x42, b"")) == b""  # no such instruction
    assert model.answer(Packet(1, Instruction.READ, bytes([86, 4]))) == b""  # past the table


def test_a_reg_write_waits_for_the_action():
    model, clock = _model()
    model.answer(Packet(1, Instruction.WRITE, bytes([40, 1])))
    assert model.answer(Packet(1, Instruction.REG_WRITE, bytes([42, 0x00, 0x02]))) == status_packet(1, 0)
    assert model.memories[1].get("Goal_Position") == 2048
    assert model.answer(Packet(BROADCAST_ID, Instruction.ACTION, b"")) == b""
    clock[0] = 2.0
    assert model.memories[1].get("Goal_Position") == 512
    assert model.plant.present()[1][0] == 512


def test_an_overload_is_in_every_answer_and_the_servo_lets_go():
    model, _ = _model()
    model.answer(Packet(2, Instruction.WRITE, bytes([40, 1])))
    model.set_errors(2, 0x20)
    assert model.answer(Packet(2, Instruction.PING, b"")) == status_packet(2, 0x20)
    assert model.memories[2].get("Torque_Enable") == 0 and model.memories[2].get("Status") == 0x20
