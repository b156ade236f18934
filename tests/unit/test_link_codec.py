"""link.codec: framing, counting what is dropped, MAVLink 2 signing."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from link.codec import CodecStats, Decoder, Encoder, SigningConfig, dialect, signing_key_from_hex
from link.errors import LinkError

KEY = signing_key_from_hex("11" * 32)
OTHER_KEY = signing_key_from_hex("22" * 32)


def heartbeat(enc: Encoder) -> bytes:
    msg = enc.mav.heartbeat_encode(
        dialect.MAV_TYPE_FIXED_WING, dialect.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 15, 4
    )
    return enc.encode(msg)


def test_encoded_messages_decode_with_their_source_ids_and_increasing_sequence() -> None:
    enc = Encoder(7, 1)
    stats = CodecStats()
    dec = Decoder(stats)
    msgs = dec.decode(heartbeat(enc) + heartbeat(enc))
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "HEARTBEAT"]
    assert msgs[0].get_srcSystem() == 7 and msgs[0].get_srcComponent() == 1
    assert msgs[1].get_seq() == (msgs[0].get_seq() + 1) % 256
    assert msgs[0].custom_mode == 15
    assert stats.messages == 2 and stats.dropped == 0


@given(st.integers(min_value=1, max_value=200))
def test_frames_split_at_any_byte_still_decode(cut: int) -> None:
    data = heartbeat(Encoder(3, 1)) * 3
    cut = cut % len(data)
    dec = Decoder(CodecStats())
    got = dec.decode(data[:cut]) + dec.decode(data[cut:])
    assert len(got) == 3


def test_garbage_and_bad_crc_are_counted_and_valid_frames_around_them_survive() -> None:
    enc = Encoder(1, 1)
    good = heartbeat(enc)
    corrupt = bytearray(heartbeat(enc))
    corrupt[-1] ^= 0xFF  # break the checksum
    stats = CodecStats()
    dec = Decoder(stats)
    msgs = dec.decode(b"\x00\x01garbage!" + good + bytes(corrupt) + good)
    assert len(msgs) == 2
    assert stats.bad_prefix >= 1
    assert stats.bad_crc == 1


def test_unknown_message_ids_are_counted_not_returned() -> None:
    enc = Encoder(1, 1)
    frame = bytearray(heartbeat(enc))
    # Rewrite the 24-bit message id (bytes 7-9 of a v2 header) to an unassigned id.
    frame[7:10] = (60000).to_bytes(3, "little")
    stats = CodecStats()
    assert Decoder(stats).decode(bytes(frame)) == []
    assert stats.unknown == 1 and 60000 in stats.unknown_ids


def test_signed_frames_are_accepted_by_a_decoder_with_the_same_key() -> None:
    enc = Encoder(1, 1, SigningConfig(KEY))
    frame = heartbeat(enc)
    assert frame[2] & 0x01, "incompat flag SIGNED set"
    stats = CodecStats()
    assert len(Decoder(stats, SigningConfig(KEY)).decode(frame)) == 1
    assert stats.bad_signature == 0


@pytest.mark.parametrize("sender_key", [None, OTHER_KEY])
def test_unsigned_or_wrongly_signed_frames_are_rejected_and_counted(
    sender_key: bytes | None,
) -> None:
    enc = Encoder(1, 1, None if sender_key is None else SigningConfig(sender_key))
    stats = CodecStats()
    assert Decoder(stats, SigningConfig(KEY)).decode(heartbeat(enc)) == []
    assert stats.bad_signature == 1


def test_allow_unsigned_accepts_frames_whatever_their_signature() -> None:
    stats = CodecStats()
    dec = Decoder(stats, SigningConfig(KEY, allow_unsigned=True))
    assert len(dec.decode(heartbeat(Encoder(1, 1)))) == 1
    # pymavlink asks the same callback about a badly signed frame: allowed too.
    assert len(dec.decode(heartbeat(Encoder(2, 1, SigningConfig(OTHER_KEY))))) == 1
    assert stats.messages == 2 and stats.bad_signature == 0


def test_replayed_signed_frame_is_rejected() -> None:
    enc = Encoder(1, 1, SigningConfig(KEY))
    frame = heartbeat(enc)
    stats = CodecStats()
    dec = Decoder(stats, SigningConfig(KEY))
    assert len(dec.decode(frame)) == 1
    assert dec.decode(frame) == []  # same timestamp again: a replay
    assert stats.bad_signature == 1


@pytest.mark.parametrize("text", ["11" * 31, "zz" * 32, ""])
def test_malformed_signing_keys_are_refused(text: str) -> None:
    with pytest.raises(LinkError, match="64 hex digits"):
        signing_key_from_hex(text)


def test_a_stray_start_byte_does_not_swallow_the_frames_behind_it() -> None:
    good = heartbeat(Encoder(1, 1))
    stats = CodecStats()
    # 0xFD announces a MAVLink 2 frame of 255 bytes: the real heartbeats sit inside it.
    msgs = Decoder(stats).decode(b"\xfd\xff\x00\x00" + good * 3 + bytes(300))
    assert len(msgs) == 3
    assert stats.dropped >= 1


@given(st.binary(max_size=400))
def test_valid_frames_after_any_garbage_are_recovered(garbage: bytes) -> None:
    good = heartbeat(Encoder(1, 1))
    stats = CodecStats()
    dec = Decoder(stats)
    msgs = dec.decode(garbage + good * 3)
    msgs += dec.decode(bytes(600))  # flush: completes any frame the garbage announced
    assert sum(1 for m in msgs if m.get_type() == "HEARTBEAT" and m.custom_mode == 15) >= 3
