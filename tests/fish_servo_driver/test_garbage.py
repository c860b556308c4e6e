"""Random and garbled bytes: the decoders raise only ProtocolError; the boards never crash."""

import random

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fish_servo_driver.emulator import MaestroBoard, Ssc32Board
from fish_servo_driver.errors import ProtocolError
from fish_servo_driver.protocols import maestro
from fish_servo_driver.protocols.ssc32 import Ssc32Protocol, decode_motion

QUERIES = [
    maestro.MaestroProtocol().position_query([0, 1, 2, 3, 4]),
    maestro.MaestroProtocol().error_query(),
    maestro.MaestroProtocol().moving_query(),
    Ssc32Protocol().position_query([0, 1, 2, 3, 4]),
    Ssc32Protocol().motion_query(),
]
DECODERS = [
    maestro.decode_position,
    maestro.decode_errors,
    maestro.decode_moving_state,
    decode_motion,
] + [q.decode for q in QUERIES]


def _decode_all(data):
    outcomes = 0
    for decode in DECODERS:
        try:
            decode(data)
        except ProtocolError:
            outcomes += 1
    return outcomes


@pytest.mark.fuzz
@given(st.binary(max_size=40))
def test_decoders_raise_only_their_own_error_on_any_bytes(data):
    _decode_all(data)


@pytest.mark.fuzz
@given(st.data())
def test_truncated_or_garbled_good_replies_raise_only_their_own_error(data):
    board = MaestroBoard()
    board.feed(maestro.MaestroProtocol().set_target(0, 1600.0))
    reply = bytearray(board.feed(QUERIES[0].request))
    cut = data.draw(st.integers(0, len(reply)))
    flips = data.draw(
        st.lists(st.tuples(st.integers(0, max(len(reply) - 1, 0)), st.integers(0, 7)), max_size=3)
    )
    for i, bit in flips:
        reply[i] ^= 1 << bit
    try:
        QUERIES[0].decode(bytes(reply[:cut]))
    except ProtocolError:
        pass


def test_a_hundred_thousand_random_bytes_through_decoders_and_boards():
    rng = random.Random(4)
    data = bytes(rng.randrange(256) for _ in range(100_000))
    errors = 0
    for start in range(0, len(data), 11):
        errors += _decode_all(data[start : start + rng.randrange(0, 12)])
    assert errors > 0  # most slices are not valid replies
    maestro_board, ssc32_board = MaestroBoard(), Ssc32Board()
    for start in range(0, len(data), 997):
        maestro_board.feed(data[start : start + 997])
        ssc32_board.feed(data[start : start + 997])
    assert maestro_board.rejected > 0 and ssc32_board.rejected > 0
    # after the garbage both boards still take a well-formed command
    # (a byte with its top bit set always starts a new command: the board resyncs)
    maestro_board.feed(maestro.MaestroProtocol().set_target(1, 1500.0))
    assert maestro_board.target[1] == 6000
    ssc32_board.feed(b'\r#1P1234\r')
    assert ssc32_board.pulse[1] == 1234.0
