"""rig.mavlink.link: framing robustness (hypothesis), loss accounting, the receive API, end of
stream, exclusive open and the clear errors. Real pyserial ports throughout: loop://, a pty, a TCP
socket."""

import os
import pty
import socket
import threading
from collections import Counter

import pytest
import serial
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rig import RigError
from rig.mavlink import dialect
from rig.mavlink.link import HOST_COMPONENT, HOST_SYSTEM, Link, LinkClosed, Parser

MOD = dialect.module()
MESSAGES = sorted(MOD.mavlink_map.values(), key=lambda cls: cls.id)
SENDERS = [(1, 1), (1, 2), (7, 200)]

# The corruption tests hold "with overwhelming probability": a damaged length byte makes the
# CRC comparison land on arbitrary bytes (a 2^-16 chance of a false match). Fixed examples keep
# CI deterministic instead of failing once in a thousand runs.
deterministic = settings(derandomize=True, database=None, deadline=None,
                         suppress_health_check=[HealthCheck.too_slow])


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX as MAVLink defines it: an oracle independent of pymavlink."""
    for b in data:
        tmp = (b ^ crc) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = ((crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)) & 0xFFFF
    return crc


def frame(cls, payload: bytes, seq: int, sender=(1, 1)) -> bytes:
    """A MAVLink v2 frame built by hand from the wire format."""
    head = bytes([0xFD, len(payload), 0, 0, seq, *sender]) + cls.id.to_bytes(3, "little")
    crc = crc16(head[1:] + payload + bytes([cls.crc_extra]))
    return head + payload + crc.to_bytes(2, "little")


@st.composite
def frames(draw, senders=SENDERS, max_frames=40):
    """[(sender, frame bytes)] with consecutive sequence numbers per sender (wrapping)."""
    seq = {s: draw(st.integers(0, 255)) for s in senders}
    out = []
    for _ in range(draw(st.integers(1, max_frames))):
        sender = draw(st.sampled_from(senders))
        cls = draw(st.sampled_from(MESSAGES))
        # Any payload bytes decode; v2 allows payloads shorter than the struct (zero-padded).
        payload = draw(st.binary(min_size=1, max_size=cls.unpacker.size))
        out.append((sender, frame(cls, payload, seq[sender], sender)))
        seq[sender] = (seq[sender] + 1) & 0xFF
    return out


# Garbage that tries hard to look like frames: start bytes, valid flags, dialect ids.
frame_like = st.builds(
    lambda n, cls, rest: bytes([0xFD, n, 0, 0, 0, 1, 1]) + cls.id.to_bytes(3, "little") + rest,
    st.integers(0, 255), st.sampled_from(MESSAGES), st.binary(max_size=40),
)
garbage = st.one_of(
    st.binary(max_size=30),
    st.lists(st.sampled_from([0xFD, 0x00, 0x01, 0xFE]), max_size=12).map(bytes),
    frame_like,
)


@st.composite
def damaged_stream(draw):
    """A stream of frames, some dropped, truncated or with a bit flipped, garbage in between.
    Returns (bytes, the frames that must come through, sender of each original frame, kept
    flags)."""
    stream, good, senders, kept = [], [], [], []
    for sender, f in draw(frames()):
        stream.append(draw(garbage) if draw(st.booleans()) else b"")
        fate = draw(st.sampled_from(["keep", "keep", "keep", "drop", "truncate", "flip"]))
        if fate == "keep":
            stream.append(f)
            good.append(f)
        elif fate == "truncate":
            stream.append(f[: draw(st.integers(1, len(f) - 1))])
        elif fate == "flip":
            bit = draw(st.integers(0, len(f) * 8 - 1))
            b = bytearray(f)
            b[bit // 8] ^= 1 << (bit % 8)
            stream.append(bytes(b))
        senders.append(sender)
        kept.append(fate == "keep")
    stream.append(draw(garbage))
    return b"".join(stream), good, senders, kept


def expected_lost(senders, kept) -> Counter:
    """What sequence numbers can reveal: frames missing between a sender's first and last
    received frames."""
    lost = Counter()
    for s in set(senders):
        fates = [k for snd, k in zip(senders, kept, strict=True) if snd == s]
        if any(fates):
            first, last = fates.index(True), len(fates) - 1 - fates[::-1].index(True)
            if n := fates[first:last].count(False):
                lost[s] = n
    return lost


def chunks(data: bytes, sizes: list[int]):
    i, k = 0, 0
    while i < len(data):
        n = sizes[k % len(sizes)]
        yield data[i : i + n]
        i, k = i + n, k + 1


def parse_all(data: bytes, sizes: list[int]):
    p = Parser()
    out = []
    for c in chunks(data, sizes):
        out += p.feed(c)
    p.flush()
    return p, out


# -- robustness -----------------------------------------------------------------------------


@deterministic
@given(damaged_stream(), st.lists(st.integers(1, 97), min_size=1, max_size=8))
def test_damaged_stream_yields_exactly_the_intact_frames(case, sizes):
    data, good, senders, kept = case
    p, out = parse_all(data, sizes)
    # Every damaged frame rejected, every intact one recovered, in order, whatever the chunking.
    assert [bytes(m.get_msgbuf()) for m in out] == good
    st_ = p.stats
    assert st_.frames == len(good)
    assert st_.lost_by_sender == expected_lost(senders, kept)
    assert st_.lost == sum(expected_lost(senders, kept).values())
    assert st_.bytes_received == len(data)
    assert st_.bytes_received == sum(map(len, good)) + st_.bytes_discarded


@deterministic
@given(frames(max_frames=20), st.data())
def test_payload_bit_flips_are_crc_errors(fs, data):
    # A flip after the header keeps the framing, so CRC-16 must catch each one, and the lost
    # count must name them once a later frame from the same sender arrives. The stream ends
    # with a good frame of another sender, as a live link goes on: without it a start byte
    # among the last damaged frames' bytes could claim a frame longer than what is left, which
    # the parser rightly waits on.
    flipped = data.draw(st.sets(st.integers(0, len(fs) - 1)))
    stream = bytearray()
    for i, (_, f) in enumerate(fs):
        b = bytearray(f)
        if i in flipped:
            bit = data.draw(st.integers(10 * 8, len(f) * 8 - 1))
            b[bit // 8] ^= 1 << (bit % 8)
        stream += b
    stream += frame(MESSAGES[0], b"\x01", 0, sender=(9, 9))
    p, out = parse_all(bytes(stream), [len(stream)])
    # each damaged frame fails its CRC; a start byte inside one (a message id of 0xFD, say)
    # may begin a false frame that fails too, so there are at least as many errors as flips
    assert p.stats.crc_errors >= len(flipped)
    assert [bytes(m.get_msgbuf()) for m in out][:-1] == \
        [f for i, (_, f) in enumerate(fs) if i not in flipped]
    kept = [i not in flipped for i in range(len(fs))]
    assert p.stats.lost_by_sender == expected_lost([s for s, _ in fs], kept)


@given(st.binary(max_size=3000), st.lists(st.integers(1, 300), min_size=1, max_size=5))
def test_random_bytes_never_raise(data, sizes):
    p, out = parse_all(data, sizes)
    assert out == [] or all(m.get_type() in {c.msgname for c in MESSAGES} for m in out)
    assert p.stats.bytes_received == len(data)
    assert p.stats.bytes_discarded == len(data) - sum(len(m.get_msgbuf()) for m in out)


@deterministic
@given(st.lists(garbage, max_size=30))
def test_frame_like_garbage_is_rejected(pieces):
    p, out = parse_all(b"".join(pieces), [64])
    assert out == []


def test_damaged_length_does_not_swallow_the_next_frames():
    # pymavlink's parse_buffer would skip the 200 claimed bytes and lose B and C with them.
    hb = MOD.MAVLink_heartbeat_message
    z, a, b, c = (frame(hb, bytes([i + 1] * 9), i) for i in range(4))
    bad = bytearray(a)
    bad[1] = 200
    for tail in (b"", bytes(300)):  # B and C at the very end (incomplete candidate) or not
        data = z + bytes(bad) + b + c + tail
        p, out = parse_all(data, [len(data)])
        assert [bytes(m.get_msgbuf()) for m in out] == [z, b, c]
        assert p.stats.lost == 1
        assert p.pending == 0


def test_partial_frame_waits_for_the_rest():
    f = frame(MOD.MAVLink_attitude_message, bytes(range(1, 29)), 5)
    p = Parser()
    assert p.feed(f[:20]) == []
    assert p.pending == 20 and p.stats.bytes_discarded == 0
    (m,) = p.feed(f[20:])
    assert m.get_type() == "ATTITUDE" and m.get_seq() == 5


def test_sequence_wrap_and_gap():
    p = Parser()
    hb = MOD.MAVLink_heartbeat_message
    p.feed(b"".join(frame(hb, b"\1", s) for s in (254, 255, 0, 3, 4)))
    assert p.stats.frames == 5
    assert p.stats.lost == 2 and p.stats.gaps == 1
    assert p.stats.lost_by_sender == {(1, 1): 2}


def test_signed_frames_are_framed_by_their_length():
    # Signing is compiled out of the firmware, but a signed frame (13 more bytes) must not
    # desynchronise the parser.
    mav = MOD.MAVLink(None, 1, 1)
    mav.signing.secret_key = bytes(32)
    mav.signing.sign_outgoing = True
    signed = heartbeat().pack(mav)
    assert signed[2] == 1 and len(signed) == 12 + 9 + 13
    plain = frame(MOD.MAVLink_heartbeat_message, bytes(9), 1)
    p, out = parse_all(signed + plain, [5])
    assert [bytes(m.get_msgbuf()) for m in out] == [signed, plain]


# -- the Link on real ports -----------------------------------------------------------------


@pytest.fixture
def loop():
    with Link("loop://") as link:
        yield link


def heartbeat():
    return MOD.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)


def ack(command):
    return MOD.MAVLink_command_ack_message(command, 0)


@deterministic
@given(damaged_stream())
def test_link_over_loop_counts_like_the_parser(case):
    data, good, senders, kept = case
    with Link("loop://") as link:
        link.port.write(data)
        out = []
        while link.port.in_waiting:
            out += link.recv(0)
        assert [bytes(m.get_msgbuf()) for m in out] == good
        assert link.stats.lost_by_sender == expected_lost(senders, kept)
        assert link.stats.bytes_received == len(data)


def test_send_uses_host_ids_and_sequence(loop):
    loop.send(heartbeat())
    loop.mav.command_long_send(1, 1, 241, 0, 1, 0, 0, 0, 0, 0, 0)
    loop.send(ack(5))
    got = loop.recv(1.0)
    assert [m.get_type() for m in got] == ["HEARTBEAT", "COMMAND_LONG", "COMMAND_ACK"]
    assert [m.get_seq() for m in got] == [0, 1, 2]
    assert {(m.get_srcSystem(), m.get_srcComponent()) for m in got} == {(HOST_SYSTEM,
                                                                        HOST_COMPONENT)}
    assert loop.stats.frames_sent == 3
    assert loop.stats.bytes_sent == sum(len(m.get_msgbuf()) for m in got)
    assert loop.stats.by_type == {"HEARTBEAT": 1, "COMMAND_LONG": 1, "COMMAND_ACK": 1}


def test_a_new_session_counts_on_its_own_and_drops_what_came_before(loop):
    hb = MOD.MAVLink_heartbeat_message
    loop.port.write(frame(hb, b"\1", 40) + ack(5).pack(MOD.MAVLink(None, 1, 1)))
    assert loop.wait_for("HEARTBEAT", timeout=1.0)  # the ACK stays queued...
    loop.new_session()  # ...until the board reboots: its numbering starts again
    loop.port.write(frame(hb, b"\1", 0) + frame(hb, b"\1", 1) + frame(hb, b"\1", 3))
    got = loop.recv(1.0)
    assert [m.get_seq() for m in got] == [0, 1, 3]  # no ACK from before
    assert loop.stats.frames == 3 and loop.stats.lost == 1 and loop.stats.gaps == 1


def test_pack_writes_nothing_and_writer_takes_the_bytes(loop):
    frame_ = loop.pack(heartbeat())
    assert loop.recv(0.05) == []
    loop.port.write(frame_)
    (m,) = loop.recv(1.0)
    assert bytes(m.get_msgbuf()) == frame_

    routed = []
    with Link("loop://", writer=routed.append) as link:
        link.send(heartbeat())
        link.mav.heartbeat_send(6, 8, 0, 0, 4, 3)
        assert link.recv(0.05) == []  # nothing went to the port
        assert [f[4] for f in routed] == [0, 1]  # sequence numbers
        assert link.stats.frames_sent == 2


def test_wait_for_keeps_the_other_messages_in_order(loop):
    sent = [heartbeat(), ack(5), MOD.MAVLink_attitude_message(1, 0, 0, 0, 0, 0, 0), ack(7),
            heartbeat()]
    for m in sent:
        loop.send(m)
    got = loop.wait_for("COMMAND_ACK", 1.0, lambda m: m.command == 7)
    assert got.command == 7
    assert loop.wait_for(("ATTITUDE", "STATUSTEXT"), 1.0).get_type() == "ATTITUDE"
    assert [m.get_seq() for m in loop.recv(0.1)] == [0, 1, 4]


def test_wait_for_timeout_names_what_was_awaited(loop):
    loop.send(heartbeat())
    with pytest.raises(RigError, match=r"timed out after 0.2 s waiting for COMMAND_ACK .*"
                                       r"HEARTBEAT 1"):
        loop.wait_for("COMMAND_ACK", 0.2)
    assert [m.get_type() for m in loop.recv(0)] == ["HEARTBEAT"]


def test_messages_iterates_until_idle(loop):
    for _ in range(5):
        loop.send(heartbeat())
    assert [m.get_seq() for m in loop.messages(timeout=0.2)] == [0, 1, 2, 3, 4]


@pytest.fixture
def server():
    srv = socket.create_server(("127.0.0.1", 0))
    yield srv
    srv.close()


def test_socket_peer_close_delivers_everything_then_raises(server, tmp_path):
    url = f"socket://127.0.0.1:{server.getsockname()[1]}"
    fs = [frame(MOD.MAVLink_rig_sample_message, bytes([i % 255 + 1]) * 51, i % 256)
          for i in range(300)]
    with Link(url, tlog=tmp_path / "run.tlog") as link:
        peer, _ = server.accept()
        # All data and the close are pending before the link reads anything: the bytes must
        # not be dropped with the connection.
        peer.sendall(b"".join(fs))
        peer.close()
        got = []
        with pytest.raises(LinkClosed, match="link closed by the other end"):
            while True:
                got += link.recv(1.0)
        assert [bytes(m.get_msgbuf()) for m in got] == fs
        assert link.stats.frames == 300 and link.stats.lost == 0
        with pytest.raises(LinkClosed):
            link.recv(0)
    assert (tmp_path / "run.tlog").stat().st_size == sum(8 + len(f) for f in fs)


def test_socket_write_to_closed_peer_raises(server):
    with Link(f"socket://127.0.0.1:{server.getsockname()[1]}") as link:
        peer, _ = server.accept()
        peer.close()
        with pytest.raises(LinkClosed):
            for _ in range(200):  # the first writes may still land in the kernel buffer
                link.send(heartbeat())
                link.recv(0.01)


@pytest.fixture
def pty_port():
    master, slave = pty.openpty()
    path = os.ttyname(slave)
    os.close(slave)
    yield master, path
    try:
        os.close(master)
    except OSError:
        pass  # the test closed it


def test_pty_receive_and_hangup(pty_port):
    master, path = pty_port
    with Link(path) as link:
        fs = [frame(MOD.MAVLink_heartbeat_message, b"\x09" * 9, i) for i in range(20)]
        os.write(master, b"".join(fs))
        got = []
        while len(got) < 20:
            got += link.recv(1.0)
        assert [bytes(m.get_msgbuf()) for m in got] == fs
        link.send(ack(3))
        assert os.read(master, 100) == _sent_ack(3)
        os.close(master)
        with pytest.raises(LinkClosed, match=path):
            link.recv(1.0)


def _sent_ack(command):
    """The frame the first send() of a fresh link produces for COMMAND_ACK(command)."""
    return bytes(ack(command).pack(MOD.MAVLink(None, HOST_SYSTEM, HOST_COMPONENT)))


def test_second_rig_run_on_the_same_port_is_refused(pty_port):
    _, path = pty_port
    with Link(path):
        in_use = rf"{path} is in use by another rig run \(pid {os.getpid()}"
        with pytest.raises(RigError, match=in_use):
            Link(path)
    with Link(path):  # released on close
        pass


def test_port_held_by_another_program_is_busy(pty_port):
    _, path = pty_port
    other = serial.serial_for_url(path, exclusive=True)
    try:
        with pytest.raises(RigError, match=rf"{path} is busy: .*close it"):
            Link(path)
    finally:
        other.close()


def test_missing_port():
    with pytest.raises(RigError, match=r"/dev/ttyNOPE9 does not exist.*`rig ports`"):
        Link("/dev/ttyNOPE9")


def test_not_a_serial_port(tmp_path):
    f = tmp_path / "plain"
    f.write_bytes(b"")
    with pytest.raises(RigError, match="is not a serial port"):
        Link(str(f))


def test_nothing_listening(server):
    port = server.getsockname()[1]
    server.close()
    with pytest.raises(RigError, match=rf"nothing is listening at socket://127.0.0.1:{port}"):
        Link(f"socket://127.0.0.1:{port}")


def test_bad_url():
    with pytest.raises(RigError, match="cannot open nope://x"):
        Link("nope://x")


@pytest.mark.skipif(os.geteuid() == 0, reason="root opens any port")
def test_permission_denied(pty_port):
    _, path = pty_port
    os.chmod(path, 0)
    with pytest.raises(RigError, match="dialout group"):
        Link(path)


def test_reads_from_another_thread_see_a_steady_stream(server):
    # The emulator harness writes while the host reads: frames split at arbitrary points by
    # TCP must all come through.
    url = f"socket://127.0.0.1:{server.getsockname()[1]}"
    fs = [frame(MOD.MAVLink_rig_sample_message, bytes([7]) * 51, i % 256) for i in range(2000)]
    with Link(url) as link:
        peer, _ = server.accept()

        def feed():
            data = b"".join(fs)
            for i in range(0, len(data), 777):
                peer.sendall(data[i : i + 777])
            peer.close()

        t = threading.Thread(target=feed)
        t.start()
        got = []
        with pytest.raises(LinkClosed):
            while True:
                got += link.recv(1.0)
        t.join()
    assert len(got) == 2000 and link.stats.lost == 0 and link.stats.bytes_discarded == 0
