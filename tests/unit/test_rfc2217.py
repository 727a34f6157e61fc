"""rig.mavlink.rfc2217's telnet decoder: the same events as telnet's rules byte by byte (pyserial's
reader, restated here), whatever the chunks the stream arrives in."""

from hypothesis import given
from hypothesis import strategies as st

from rig.mavlink.rfc2217 import IAC, NEGOTIATIONS, SB, SE, TelnetDecoder

NOP = b"\xf1"


def byte_by_byte(stream: bytes) -> list:
    """Telnet's rules one byte at a time, as pyserial's rfc2217 reader applies them."""
    events, mode, sub, command = [], "normal", None, None
    for b in (stream[i:i + 1] for i in range(len(stream))):
        if mode == "normal":
            if b == IAC:
                mode = "iac"
            elif sub is not None:
                sub += b
            else:
                events.append(("data", b))
        elif mode == "iac":
            mode = "normal"
            if b == IAC:
                if sub is not None:
                    sub += IAC
                else:
                    events.append(("data", IAC))
            elif b == SB:
                sub = bytearray()
            elif b == SE:
                events.append(("subnegotiation", bytes(sub or b"")))
                sub = None
            elif b in NEGOTIATIONS:
                command, mode = b, "negotiate"
            else:
                events.append(("command", b))
        else:
            events.append(("negotiate", command, b))
            mode = "normal"
    return merged(events)


def merged(events: list) -> list:
    out = []
    for e in events:
        if e[0] == "data" and out and out[-1][0] == "data":
            out[-1] = ("data", out[-1][1] + e[1])
        else:
            out.append(e)
    return out


def escaped(data: bytes) -> bytes:
    return data.replace(IAC, IAC + IAC)


pieces = st.one_of(
    st.binary(max_size=40).map(escaped),  # serial data, 0xFF doubled
    st.tuples(st.sampled_from(NEGOTIATIONS), st.binary(min_size=1, max_size=1))
    .map(lambda t: IAC + t[0] + t[1]),
    st.binary(max_size=8).map(lambda b: IAC + SB + escaped(b) + IAC + SE),
    st.just(IAC + NOP),
)


@given(st.lists(pieces, max_size=30).map(b"".join), st.lists(st.integers(1, 64), max_size=40))
def test_chunked_decoding_gives_the_events_of_byte_by_byte_decoding(stream, cuts):
    decoder, events, at = TelnetDecoder(), [], 0
    for size in cuts:
        events += decoder.feed(stream[at:at + size])
        at += size
    events += decoder.feed(stream[at:])
    assert merged(events) == byte_by_byte(stream)


@given(st.binary(max_size=200))
def test_serial_data_comes_back_whole_and_0xff_once(data):
    assert merged(TelnetDecoder().feed(escaped(data))) == ([("data", data)] if data else [])


def test_a_negotiation_split_over_chunks_is_one_event():
    decoder = TelnetDecoder()
    assert decoder.feed(b"ab" + IAC) == [("data", b"ab")]
    assert decoder.feed(NEGOTIATIONS[0]) == []
    assert decoder.feed(b"\x2c" + b"cd") == [("negotiate", NEGOTIATIONS[0], b"\x2c"),
                                            ("data", b"cd")]
