"""MAVLink 2 framing with pymavlink's generated ardupilotmega dialect, as a codec only.

pymavlink's `MAVLink` class is used with `file=None`: we never call its `send`
or `mavutil`'s blocking loops. `Encoder.encode` packs a message built with the
dialect's `*_encode` helpers into bytes (sequence numbers and, optionally, a
MAVLink 2 signature); `Decoder.decode` turns received bytes into messages with
`parse_buffer` and `robust_parsing = True`, so junk becomes counted
`BAD_DATA` instead of an exception.

One `Decoder` per peer (per TCP connection, per UDP source address, per serial
port): a parser keeps partial frames, and two peers' bytes must never be
interleaved in one parser.

Signing (MAVLink 2, https://mavlink.io/en/guide/message_signing.html): with a
`SigningConfig` every outgoing frame is signed with the 32-byte key, and an
incoming frame that is unsigned or badly signed is dropped (and counted)
unless `allow_unsigned` is set. The key comes from the fleet file as 64 hex
digits (`signing_key_from_hex`).

`CodecStats` counts what was dropped: bad CRCs, bad signatures, bytes that
were not a frame at all, and well-framed messages of an id the dialect does
not know. Counters only ever go up; several decoders may share one instance.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink2

from link.errors import LinkError

MAVLink = mavlink2.MAVLink
MAVLinkMessage = mavlink2.MAVLink_message
dialect: Any = mavlink2
"""The generated dialect module (constants, message classes)."""

_SIGNING_EPOCH_UNIX_S = 1_420_070_400.0
"""MAVLink signing timestamps count 10 us units from 2015-01-01T00:00:00Z."""


def signing_key_from_hex(key_hex: str) -> bytes:
    """64 hex digits -> the 32-byte MAVLink 2 signing key; `LinkError` if malformed."""
    text = key_hex.strip()
    if len(text) != 64:
        raise LinkError(f"signing key must be 64 hex digits, got {len(text)} characters")
    try:
        return bytes.fromhex(text)
    except ValueError as exc:
        raise LinkError("signing key must be 64 hex digits (0-9, a-f)") from exc


def signing_timestamp_now(unix_s: float | None = None) -> int:
    """The current MAVLink signing timestamp (10 us units since 2015-01-01 UTC)."""
    now = time.time() if unix_s is None else unix_s
    return int((now - _SIGNING_EPOCH_UNIX_S) * 100_000)


@dataclass(frozen=True)
class SigningConfig:
    """MAVLink 2 signing for one link."""

    key: bytes
    """The 32-byte secret key."""
    allow_unsigned: bool = False
    """Accept unsigned incoming frames (outgoing ones are still signed)."""
    link_id: int = 0
    """The link id written into our signatures (0-255)."""

    def __post_init__(self) -> None:
        if len(self.key) != 32:
            raise LinkError(f"signing key must be 32 bytes, got {len(self.key)}")
        if not 0 <= self.link_id <= 255:
            raise LinkError(f"signing link_id must be 0-255, got {self.link_id}")


@dataclass
class CodecStats:
    """Receive-side counters, shared by the decoders of one connection."""

    messages: int = 0
    """Frames decoded into a known message and passed on."""
    bytes_in: int = 0
    """Bytes fed to the decoders."""
    bad_crc: int = 0
    """Frames whose checksum did not match."""
    bad_signature: int = 0
    """Frames rejected by signing: unsigned when signing is required, or a bad signature."""
    bad_prefix: int = 0
    """Runs of bytes that were not the start of a frame (line noise, garbage)."""
    bad_other: int = 0
    """Frames rejected for another reason (bad length, bad flags, truncated payload)."""
    unknown: int = 0
    """Well-framed messages whose id the dialect does not know."""
    unknown_ids: set[int] = field(default_factory=set)
    """The distinct unknown message ids seen."""

    @property
    def dropped(self) -> int:
        """Everything that did not become a message."""
        return self.bad_crc + self.bad_signature + self.bad_prefix + self.bad_other + self.unknown

    def as_dict(self) -> dict[str, int]:
        """Counters as a plain dict (for logs and JSON)."""
        return {
            "messages": self.messages,
            "bytes_in": self.bytes_in,
            "bad_crc": self.bad_crc,
            "bad_signature": self.bad_signature,
            "bad_prefix": self.bad_prefix,
            "bad_other": self.bad_other,
            "unknown": self.unknown,
        }


def _new_mav(
    system_id: int, component_id: int, signing: SigningConfig | None, *, sign_outgoing: bool
) -> Any:
    mav = MAVLink(None, srcSystem=system_id, srcComponent=component_id)
    mav.robust_parsing = True
    if signing is not None:
        mav.signing.secret_key = signing.key
        mav.signing.link_id = signing.link_id
        mav.signing.timestamp = signing_timestamp_now()
        mav.signing.sign_outgoing = sign_outgoing
        allow = signing.allow_unsigned
        # pymavlink rejects an unsigned frame unless this callback says yes.
        mav.signing.allow_unsigned_callback = lambda _mav, _msgid: allow
    return mav


class Encoder:
    """Packs outgoing messages for one link: our system/component ids, sequence, signature.

    Build messages with `encoder.mav.<name>_encode(...)` (the dialect's helpers) or
    any `MAVLink_message`, then `encode()` them to bytes.
    """

    def __init__(
        self, system_id: int, component_id: int = 190, signing: SigningConfig | None = None
    ) -> None:
        if not 1 <= system_id <= 255:
            raise LinkError(f"system id must be 1-255, got {system_id}")
        self.mav: Any = _new_mav(system_id, component_id, signing, sign_outgoing=True)
        self.signing = signing

    @property
    def system_id(self) -> int:
        return int(self.mav.srcSystem)

    @property
    def component_id(self) -> int:
        return int(self.mav.srcComponent)

    def encode(self, msg: Any) -> bytes:
        """Frame `msg` as MAVLink 2 (signed if configured) and advance the sequence number."""
        if self.signing is not None:
            # Keep the signing clock at least at wall time, as the spec asks.
            self.mav.signing.timestamp = max(self.mav.signing.timestamp, signing_timestamp_now())
        buf: bytes = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.mav.total_packets_sent += 1
        self.mav.total_bytes_sent += len(buf)
        return buf


class Decoder:
    """Parses one peer's byte stream into messages, counting and dropping the rest."""

    def __init__(self, stats: CodecStats, signing: SigningConfig | None = None) -> None:
        self.stats = stats
        self._mav: Any = _new_mav(255, 0, signing, sign_outgoing=False)

    def decode(self, data: bytes) -> list[Any]:
        """Feed bytes; return the complete, valid, known messages they finish."""
        self.stats.bytes_in += len(data)
        mav = self._mav
        out: list[Any] = []
        chunk: bytes = data
        # Bounded: every resync drops at least one byte of what is buffered.
        for _ in range(len(data) + len(mav.buf) + 8):
            msg = mav.parse_char(chunk)
            chunk = b""
            if msg is None:
                break
            mtype = msg.get_type()
            if mtype == "BAD_DATA":
                reason = str(getattr(msg, "reason", ""))
                self._count_bad(reason)
                if "prefix" not in reason.lower() and "signature" not in reason.lower():
                    chunk = self._resync(bytes(msg.data))
            elif mtype.startswith("UNKNOWN_"):
                self.stats.unknown += 1
                self.stats.unknown_ids.add(int(mtype[len("UNKNOWN_") :]))
                # pymavlink cannot check the CRC of an id it does not know, so this may
                # be line noise that happened to start with 0xFD: rescan it too.
                chunk = self._resync(bytes(msg.data))
            else:
                self.stats.messages += 1
                out.append(msg)
        if mav.buf_index > 4096:
            # pymavlink only frees its buffer when it drains completely, which a
            # busy stream (a frame always straddling reads) never does.
            mav.buf = mav.buf[mav.buf_index :]
            mav.buf_index = 0
        return out

    def _resync(self, bad_frame: bytes) -> bytes:
        """After a frame that failed to decode, rescan from the byte after its false start.

        A stray 0xFD/0xFE in line noise announces a frame of up to 280 bytes; without
        this, the real frames inside that span would be thrown away with it.
        """
        mav = self._mav
        rest = bytes(mav.buf[mav.buf_index :])
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = dialect.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False
        return bad_frame[1:] + rest

    def _count_bad(self, reason: str) -> None:
        low = reason.lower()
        if "crc" in low:
            self.stats.bad_crc += 1
        elif "signature" in low:
            self.stats.bad_signature += 1
        elif "prefix" in low:
            self.stats.bad_prefix += 1
        else:
            self.stats.bad_other += 1
