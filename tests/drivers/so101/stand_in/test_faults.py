from lfp_baxter.drivers.so101.stand_in.faults import ServoFaults


def test_a_servo_silent_for_two_packets_hears_the_third():
    faults = ServoFaults(silent_packets=2)
    assert [faults.hears(0.0) for _ in range(3)] == [False, False, True]


def test_a_servo_silent_from_a_time_hears_nothing_from_then_on():
    faults = ServoFaults(silent_from=5.0)
    assert faults.hears(4.9) and not faults.hears(5.0) and not faults.hears(100.0)


def test_a_corrupt_reply_has_its_checksum_and_nothing_else_changed_for_the_number_asked():
    faults = ServoFaults(corrupt_replies=1)
    reply = bytes.fromhex("ffff010200fc")
    garbled = faults.garble(reply)
    assert garbled[:-1] == reply[:-1] and garbled[-1] != reply[-1]
    assert faults.garble(reply) == reply
