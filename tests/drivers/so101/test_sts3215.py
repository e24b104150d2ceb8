import math

import pytest

from lfp_baxter.drivers.so101.sts3215 import (MAX_SPEED_TICKS_PER_S, REGISTERS, TICKS_PER_TURN, decode_sign_magnitude,
                                              encode_sign_magnitude, error_names, radians_to_ticks, ticks_to_radians)


def test_no_two_registers_overlap_and_each_says_its_access():
    spans = sorted((r.address, r.end, r.name) for r in REGISTERS.values())
    assert all(end <= next_start for (_, end, _), (next_start, _, _) in zip(spans, spans[1:]))
    assert {r.access for r in REGISTERS.values()} == {"R", "RW"}
    assert REGISTERS["Goal_Position"].address == 42 and REGISTERS["Present_Position"].address == 56


@pytest.mark.parametrize("value, bit, raw", [(0, 15, 0), (2047, 11, 2047), (-2047, 11, 2047 | 1 << 11),
                                             (-1, 15, 0x8001), (-5, 10, 5 | 1 << 10)])
def test_sign_magnitude_both_ways(value, bit, raw):
    assert encode_sign_magnitude(value, bit) == raw and decode_sign_magnitude(raw, bit) == value


def test_a_value_too_large_for_its_register_is_refused():
    with pytest.raises(ValueError, match="2048 does not fit"):
        encode_sign_magnitude(2048, 11)


def test_error_bits_are_named_and_unknown_ones_numbered():
    assert error_names(0x20) == ["overload"]
    assert error_names(0x05) == ["input voltage", "overheat"]
    assert error_names(0x10) == ["bit 4"]


def test_a_turn_is_4096_ticks_and_the_speed_is_60_degrees_in_0_222_s():
    assert radians_to_ticks(2 * math.pi) == TICKS_PER_TURN and ticks_to_radians(1024) == pytest.approx(math.pi / 2)
    assert MAX_SPEED_TICKS_PER_S * 0.222 == pytest.approx(TICKS_PER_TURN / 6)
