from lfp_baxter.drivers.so101.stand_in.memory import MEMORY_SIZE, ServoMemory
from lfp_baxter.drivers.so101.sts3215 import REGISTERS


def test_a_new_servo_reads_as_a_factory_sts3215_where_its_shaft_is():
    memory = ServoMemory(3, 1234)
    assert memory.read(3, 2) == (777).to_bytes(2, "little")
    assert memory.get("ID") == 3 and memory.get("Torque_Enable") == 0
    assert memory.get("Present_Position") == 1234 and memory.get("Goal_Position") == 1234
    assert memory.get("Max_Position_Limit") == 4095
    assert memory.read(MEMORY_SIZE - 1, 2) is None


def test_signed_registers_are_sign_magnitude():
    memory = ServoMemory(1, 0)
    memory.set("Present_Velocity", -300)
    assert memory.read(58, 2) == (300 | 1 << 15).to_bytes(2, "little")
    memory.set("Present_Load", -5)
    assert memory.read(60, 2) == (5 | 1 << 10).to_bytes(2, "little")
    assert memory.get("Present_Load") == -5


def test_a_write_keeps_read_only_bytes_and_the_id_and_clamps_the_goal_to_the_limits():
    memory = ServoMemory(1, 2000)
    changed = memory.write(56, b"\x00\x00")
    assert changed == [] and memory.get("Present_Position") == 2000
    memory.write(REGISTERS["ID"].address, b"\x09")
    assert memory.servo_id == 1
    memory.write(REGISTERS["Max_Position_Limit"].address, (3000).to_bytes(2, "little"))
    changed = memory.write(REGISTERS["Goal_Position"].address, (3500).to_bytes(2, "little"))
    assert [r.name for r in changed] == ["Goal_Position"] and memory.get("Goal_Position") == 3000


def test_the_homing_offset_shifts_the_present_position_and_the_goal_on_the_shaft():
    memory = ServoMemory(1, 100)
    memory.set("Homing_Offset", -1948)  # the shaft's 100 reads 2048
    memory.show_shaft(100, 0, 0)
    assert memory.get("Present_Position") == 2048
    memory.set("Goal_Position", 2148)
    assert memory.goal_shaft_ticks() == 200
    memory.show_shaft(4000, 5, 0)  # 4000 + 1948 wraps past the turn
    assert memory.get("Present_Position") == (4000 + 1948) % 4096 and memory.get("Moving") == 1
