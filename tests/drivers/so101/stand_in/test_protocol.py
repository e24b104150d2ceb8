from lfp_baxter.drivers.so101.stand_in.protocol import (Instruction, Packet, PacketReader, checksum,
                                                        instruction_packet, status_packet)


def test_packets_are_framed_as_the_protocol_manual_says():
    # By hand: PING to servo 1 is FF FF, id 01, length 02, instruction 01, then ~(01+02+01) = FB.
    assert instruction_packet(1, Instruction.PING) == bytes.fromhex("ffff010201fb")
    # READ of 2 bytes at 3: ~(01+04+02+03+02) = ~0x0C = F3.
    assert instruction_packet(1, Instruction.READ, bytes([3, 2])) == bytes.fromhex("ffff01040203 02f3".replace(" ", ""))
    # A status packet from servo 1, no error, data 09 03: ~(01+04+00+09+03) = ~0x11 = EE.
    assert status_packet(1, 0, bytes([9, 3])) == bytes.fromhex("ffff0104000903ee")
    assert checksum(bytes([0xFE, 0x04, 0x03, 0x28, 0x00])) == (~(0xFE + 4 + 3 + 0x28) & 0xFF)


def test_the_reader_frames_packets_split_anywhere_and_skips_noise():
    stream = b"\x00\x13" + instruction_packet(1, Instruction.PING) + instruction_packet(2, Instruction.READ, b"\x38\x02")
    for cut in range(len(stream) + 1):
        reader = PacketReader()
        packets = reader.feed(stream[:cut]) + reader.feed(stream[cut:])
        assert packets == [Packet(1, Instruction.PING, b""), Packet(2, Instruction.READ, b"\x38\x02")], cut


def test_a_packet_with_a_wrong_checksum_is_dropped_and_counted_and_the_next_one_still_read():
    bad = bytearray(instruction_packet(1, Instruction.PING))
    bad[-1] ^= 0x01
    reader = PacketReader()
    assert reader.feed(bytes(bad) + instruction_packet(3, Instruction.PING)) == [Packet(3, Instruction.PING, b"")]
    assert reader.bad_checksums == 1


def test_a_third_0xff_before_the_id_is_not_taken_for_an_id():
    reader = PacketReader()
    assert reader.feed(b"\xff" + instruction_packet(4, Instruction.PING)) == [Packet(4, Instruction.PING, b"")]
