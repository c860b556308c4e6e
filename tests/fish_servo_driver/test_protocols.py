"""Encoders and decoders against the byte layouts written out from the boards' manuals.

Every expected byte string here is typed in from the documents (the Maestro user's guide,
section 5.e "Command Reference"; the SSC-32U user guide, "Command Formatting"), never
produced by the encoder under test.
"""

import pytest

from fish_servo_driver.errors import ProtocolError, ServoError
from fish_servo_driver.protocols import PROTOCOLS, make_protocol
from fish_servo_driver.protocols import maestro as m
from fish_servo_driver.protocols.ssc32 import Ssc32Protocol


@pytest.fixture
def compact():
    return m.MaestroProtocol()


@pytest.fixture
def pololu():
    return m.MaestroProtocol(device_number=12)


def test_maestro_set_target_matches_the_guide_example(compact):
    # the guide: channel 2 to 1500 us = 6000 quarter-us -> 0x84, 0x02, 0x70, 0x2E
    assert compact.set_target(2, 1500.0) == bytes([0x84, 0x02, 0x70, 0x2E])


def test_maestro_pololu_form_carries_the_device_number_and_clears_the_top_bit(pololu):
    assert pololu.set_target(2, 1500.0) == bytes([0xAA, 0x0C, 0x04, 0x02, 0x70, 0x2E])


def test_maestro_targets_are_in_quarter_microseconds(compact):
    # 1500.25 us = 6001 = 0x1771; 2000 us = 8000 = 0x1F40 -> low7 0x40, high7 0x3E
    assert compact.set_target(0, 1500.25) == bytes([0x84, 0x00, 0x71, 0x2E])
    assert compact.set_target(5, 2000.0) == bytes([0x84, 0x05, 0x40, 0x3E])


def test_maestro_target_zero_stops_the_pulses(compact):
    assert compact.limp([0, 1]) == bytes([0x84, 0x00, 0x00, 0x00, 0x84, 0x01, 0x00, 0x00])


def test_maestro_set_speed_matches_the_guide_example(compact):
    # the guide: speed 140 on channel 0 -> 0x87, 0x00, 0x0C, 0x01; 140 units = 3500 us/s
    assert compact.set_speed(0, 3500.0) == bytes([0x87, 0x00, 0x0C, 0x01])
    assert compact.set_speed(3, 0.0) == bytes([0x87, 0x03, 0x00, 0x00])


def test_maestro_set_acceleration_go_home_and_queries(compact, pololu):
    assert compact.set_acceleration(1, 4) == bytes([0x89, 0x01, 0x04, 0x00])
    assert compact.go_home() == bytes([0xA2])
    assert pololu.go_home() == bytes([0xAA, 0x0C, 0x22])
    q = compact.position_query([0, 3])
    assert q.request == bytes([0x90, 0x00, 0x90, 0x03]) and q.reply_length == 4
    assert pololu.position_query([1]).request == bytes([0xAA, 0x0C, 0x10, 0x01])
    e = compact.error_query()
    assert e.request == bytes([0xA1]) and e.reply_length == 2
    assert compact.moving_query().request == bytes([0x93])


def test_maestro_replies_decode_low_byte_first(compact):
    # position 6000 quarter-us = 0x1770 -> reply 0x70, 0x17
    assert m.decode_position(bytes([0x70, 0x17])) == 1500.0
    q = compact.position_query([0, 3])
    assert q.decode(bytes([0x70, 0x17, 0x40, 0x1F])) == {0: 1500.0, 3: 2000.0}
    code, texts = m.decode_errors(bytes([0x10, 0x00]))  # bit 4
    assert code == 0x10 and len(texts) == 1 and 'protocol error' in texts[0]
    assert m.decode_errors(bytes([0x00, 0x01]))[1][0].startswith('script program counter')
    assert m.decode_moving_state(b'\x01') is True


@pytest.mark.parametrize(
    'reply, match',
    [
        (b'', 'is 2 bytes, received 0'),
        (b'\x70', 'is 2 bytes, received 1'),
        (b'\x70\x17\x00', 'is 2 bytes, received 3'),
        (bytes([0xFF, 0xFF]), 'beyond any 14-bit target'),
    ],
)
def test_maestro_position_decoder_names_what_is_wrong(reply, match):
    with pytest.raises(ProtocolError, match=match):
        m.decode_position(reply)


def test_maestro_error_decoder_rejects_undefined_bits():
    with pytest.raises(ProtocolError, match='not defined'):
        m.decode_errors(bytes([0x00, 0x80]))


def test_maestro_refuses_channels_and_values_it_cannot_express(compact):
    with pytest.raises(ServoError, match='channel must be an integer 0..23'):
        compact.set_target(24, 1500.0)
    with pytest.raises(ServoError, match='14 bits'):
        compact.set_target(0, 5000.0)
    with pytest.raises(ServoError, match='device number'):
        m.MaestroProtocol(device_number=128)


def test_ssc32_group_move_matches_the_manual():
    p = Ssc32Protocol()
    assert p.set_targets({0: 1500.0, 5: 1750.0}, move_time_s=1.0) == b'#0P1500#5P1750T1000\r'
    assert p.set_targets({31: 500.4}) == b'#31P500\r'
    assert p.set_targets({2: 2499.6}) == b'#2P2500\r'


def test_ssc32_limp_is_pulse_width_zero():
    assert Ssc32Protocol().limp([3, 4]) == b'#3P0#4P0\r'


def test_ssc32_queries_and_replies():
    p = Ssc32Protocol()
    q = p.position_query([0, 1, 2])
    assert q.request == b'QP0 QP1 QP2\r' and q.reply_length == 3
    # the manual: QP answers pulse / 10 as one binary byte (1500 us -> 150)
    assert q.decode(bytes([150, 175, 50])) == {0: 1500.0, 1: 1750.0, 2: 500.0}
    mq = p.motion_query()
    assert mq.request == b'Q\r'
    assert mq.decode(b'+') is True and mq.decode(b'.') is False


@pytest.mark.parametrize(
    'reply, match',
    [
        (bytes([150]), 'answer 2 bytes, received 1'),
        (bytes([150, 251]), 'outside 500-2500'),
        (bytes([150, 49]), 'outside 500-2500'),
    ],
)
def test_ssc32_position_decoder_names_what_is_wrong(reply, match):
    with pytest.raises(ProtocolError, match=match):
        Ssc32Protocol().position_query([0, 1]).decode(reply)


def test_ssc32_refuses_pulses_outside_500_to_2500_us():
    with pytest.raises(ProtocolError, match='500-2500 us'):
        Ssc32Protocol().set_targets({0: 2600.0})


def test_every_registered_protocol_can_be_made_and_unknown_ones_are_named():
    for name in PROTOCOLS:
        assert make_protocol(name).name == name
    with pytest.raises(ServoError, match="unknown protocol 'dynamixel'; known: maestro"):
        make_protocol('dynamixel')
