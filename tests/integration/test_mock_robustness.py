"""Robustness of `uavplan-mock`: fuzzing, signing, several and returning clients."""

from __future__ import annotations

import random
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav

pytestmark = pytest.mark.integration

KEY = bytes(range(32))


def _valid_frames(rng: random.Random, packer: mav.MAVLink, sysid: int) -> list[bytes]:
    """Well-formed frames with random contents: for us, for other systems, of many types."""
    f = rng.uniform
    wild = [float("nan"), float("inf"), -1e30, 1e30, 0.0, -1.0]

    def num() -> float:
        return rng.choice(wild) if rng.random() < 0.2 else f(-1000, 1000)

    target = sysid if rng.random() < 0.7 else rng.choice([0, sysid + 1, 77, 255])
    cmd = rng.choice([16, 17, 20, 22, 176, 178, 186, 192, 400, 410, 512, 520, 43000, 43001, 43002,
                      rng.randrange(65536)])  # fmt: skip
    choices = [
        mav.MAVLink_command_long_message(target, 1, cmd, 0, *(num() for _ in range(7))),
        mav.MAVLink_command_int_message(
            target, 1, rng.randrange(20), cmd, 0, 0, *(num() for _ in range(4)),
            rng.randrange(-(2**31), 2**31), rng.randrange(-(2**31), 2**31), num(),
        ),
        mav.MAVLink_set_mode_message(target, rng.randrange(256), rng.randrange(30)),
        mav.MAVLink_param_set_message(
            target, 1, rng.choice([b"ROLL_LIMIT_DEG", b"WP_LOITER_RAD", b"NOPE", b"TKOFF_ALT",
                                   b"AIRSPEED_CRUISE"]), num(), 9,
        ),
        mav.MAVLink_param_request_read_message(target, 1, b"X", rng.randrange(-1, 40)),
        mav.MAVLink_mission_item_int_message(
            target, 1, 0, rng.randrange(12), 16, rng.randrange(4), 1, num(), num(), num(), num(),
            rng.randrange(-(2**31), 2**31), rng.randrange(-(2**31), 2**31), num(),
        ),
        mav.MAVLink_timesync_message(0, rng.randrange(2**62)),
        mav.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3),
        mav.MAVLink_mission_request_list_message(target, 1, rng.randrange(3)),
    ]  # fmt: skip
    frame = rng.choice(choices).pack(packer)
    packer.seq = (packer.seq + 1) % 256
    return [frame]


def _mutate(rng: random.Random, frame: bytes) -> bytes:
    b = bytearray(frame)
    kind = rng.randrange(4)
    if kind == 0 and len(b) > 2:  # bit flips (bad CRC, odd lengths)
        for _ in range(rng.randint(1, 3)):
            b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
    elif kind == 1:  # truncation
        b = b[: rng.randrange(1, len(b))]
    elif kind == 2:  # unknown message id with a plausible header
        b[7:10] = bytes([rng.randrange(256), rng.randrange(256), rng.randrange(1, 256)])
    else:  # pure garbage, sometimes starting with a magic byte
        b = bytearray(rng.randbytes(rng.randint(1, 300)))
        if rng.random() < 0.5:
            b[0] = rng.choice([0xFD, 0xFE])
    return bytes(b)


def test_fuzzed_frames_are_ignored_and_counted_and_the_vehicle_still_answers(
    mock, mav_client
) -> None:
    proc = mock(["--vehicles", "1", "--airborne", "--speedup", "10"])
    rng = random.Random(1234)
    packer = mav.MAVLink(None, srcSystem=255, srcComponent=190)
    fuzz = mav_client(proc.port(0))
    fuzz.wait_heartbeat()
    deadline = time.monotonic() + 3.0  # a few seconds of fuzzing, bounded in frames too
    for _ in range(200_000):
        frame = _valid_frames(rng, packer, 1)[0]
        fuzz.send_raw(_mutate(rng, frame) if rng.random() < 0.6 else frame)
        if time.monotonic() > deadline:
            break
    fuzz.close()

    # A fresh client: the vehicle is alive and answers correctly.
    c = mav_client(proc.port(0))
    hb = c.wait_heartbeat()
    assert hb.type == mav.MAV_TYPE_FIXED_WING and hb.get_srcSystem() == 1
    ack = c.command_long(512, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    assert c.set_mode(15).result == mav.MAV_RESULT_ACCEPTED
    assert c.command_int(43002, 0, 90, 5).result == mav.MAV_RESULT_ACCEPTED
    c.send(mav.MAVLink_param_request_read_message(1, 1, b"MAV_SYSID", -1))
    assert c.recv("PARAM_VALUE").param_value == 1
    pos = c.recv("GLOBAL_POSITION_INT")
    assert abs(pos.lat) <= 900_000_000 and abs(pos.lon) <= 1_800_000_000

    assert proc.stop() == 0
    counters = proc.stats()["counters"]
    assert counters["bad_data"] > 100
    assert counters["other_system"] > 10
    assert counters["handled"] > 100
    assert counters.get("handler_errors", 0) == 0


def test_signed_mock_rejects_unsigned_and_wrongly_signed_clients(mock, mav_client) -> None:
    proc = mock(["--vehicles", "1", "--speedup", "5", "--signing-key", KEY.hex()])
    unsigned = mav_client(proc.port(0))
    hb = unsigned.wait_heartbeat()  # it can listen: the mock's frames are signed
    assert hb.get_header().incompat_flags & mav.MAVLINK_IFLAG_SIGNED
    with pytest.raises(TimeoutError):
        unsigned.set_mode(12, timeout_s=2.0)
    # A client with the wrong key cannot verify the mock's frames, and the mock drops its own.
    wrong = mav_client(proc.port(0), signing_key=bytes(32))
    wrong.target_system = 1
    wrong.send(mav.MAVLink_command_long_message(1, 1, 176, 0, 1, 12, 0, 0, 0, 0, 0))
    assert not wrong.collect(1.0) and wrong.bad > 0
    unsigned.drain()
    assert unsigned.recv("HEARTBEAT").custom_mode == 0  # nothing changed

    signed = mav_client(proc.port(0), signing_key=KEY)
    hb = signed.wait_heartbeat()
    assert hb.get_signed() and hb.get_link_id() == 0  # verified with the key; TCP link 0
    assert signed.set_mode(12).result == mav.MAV_RESULT_ACCEPTED
    assert signed.recv("HEARTBEAT", lambda h: h.custom_mode == 12).custom_mode == 12
    assert signed.bad == 0  # every frame from the mock verified with the shared key

    assert proc.stop() == 0
    assert proc.stats()["counters"]["bad_data"] >= 2  # the two rejected commands


def test_clients_share_a_vehicle_and_can_reconnect(mock, mav_client) -> None:
    proc = mock(["--vehicles", "2", "--speedup", "5"])
    a, b = mav_client(proc.port(1)), mav_client(proc.port(1))
    assert a.wait_heartbeat().get_srcSystem() == 2
    assert b.wait_heartbeat().get_srcSystem() == 2
    assert a.set_mode(12).result == 0
    assert b.recv("HEARTBEAT", lambda h: h.custom_mode == 12).custom_mode == 12
    a.close()
    again = mav_client(proc.port(1))
    assert again.wait_heartbeat().custom_mode == 12
    assert again.set_mode(11).result == 0
    assert b.recv("HEARTBEAT", lambda h: h.custom_mode == 11).custom_mode == 11


def test_udp_out_streams_every_vehicle_to_a_gcs_port_and_takes_commands_back(mock) -> None:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    # The GCS is not up yet when the mock starts sending (as with SITL's --out).
    udp = ["--udp-out", f"127.0.0.1:{port}"]
    proc = mock(["--vehicles", "2", "--speedup", "5", "--latency", "20", *udp])
    time.sleep(0.5)
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", port))
    gcs.settimeout(0.2)
    try:
        parser = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        peers: dict[int, tuple[str, int]] = {}
        deadline = time.monotonic() + 15
        while len(peers) < 2 and time.monotonic() < deadline:
            try:
                data, addr = gcs.recvfrom(65536)
            except TimeoutError:
                continue
            for m in parser.parse_buffer(data) or []:
                if m.get_type() == "HEARTBEAT":
                    peers[m.get_srcSystem()] = addr
        assert sorted(peers) == [1, 2] and peers[1] != peers[2]
        # A command sent back to vehicle 2's source address is answered on UDP.
        cmd = mav.MAVLink_command_long_message(2, 1, 176, 0, 1, 12, 0, 0, 0, 0, 0)
        gcs.sendto(cmd.pack(parser), peers[2])
        acks = []
        deadline = time.monotonic() + 10
        while not acks and time.monotonic() < deadline:
            try:
                data, addr = gcs.recvfrom(65536)
            except TimeoutError:
                continue
            acks += [m for m in parser.parse_buffer(data) or [] if m.get_type() == "COMMAND_ACK"]
        assert acks and acks[0].get_srcSystem() == 2 and acks[0].result == 0
        assert proc.stop() == 0  # and it shuts down cleanly with its latency queues
    finally:
        gcs.close()
