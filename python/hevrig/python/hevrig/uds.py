"""The ECU's diagnostics for udsoncan: its data identifiers' codecs, from the
table the ECU itself is built from (`dbc/diagnostics.toml`), so a bench
script is three lines:

    from hevrig.uds import client_config, REQUEST_ID, RESPONSE_ID
    conn = udsoncan.connections.IsoTPSocketConnection("vcan0", isotp.Address(
        isotp.AddressingMode.Normal_11bits, txid=REQUEST_ID, rxid=RESPONSE_ID))
    with udsoncan.client.Client(conn, config=client_config()) as c:
        c.read_data_by_identifier_first(did("Soc"))

A value reads as what it means: a number (an f32 as a float), a string
(ascii, its padding stripped), the name of a value where the DID has a
value table, the raw bytes of a record.
"""
from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from typing import Any, Optional

from . import _native

#: Physical requests, tester to ECU (DIAG_PhysicalRequest).
REQUEST_ID = 0x7E0
#: Functional requests (DIAG_FunctionalRequest).
FUNCTIONAL_ID = 0x7DF
#: The ECU's responses (DIAG_PhysicalResponse).
RESPONSE_ID = 0x7E8

#: The extended data record 0x01's length (0x19 0x06): occurrence counter
#: (u16), aging counter and threshold (u8 each), last occurrence (u32 ms),
#: the CAN ID behind it (u16).
EXTENDED_DATA_SIZE = 10


def bench_key(seed: bytes) -> bytes:
    """SecurityAccess level 1's key for `seed`: the CRC-32 of the bench's
    secret and the seed, big-endian (zlib's CRC: not the ECU's code)."""
    return zlib.crc32(bytes(_native.bench_secret()) + bytes(seed)).to_bytes(4, "big")


def security_algo(level: int, seed: bytes, params: Any = None) -> bytes:
    """udsoncan's `security_algo`: the bench key (level 1)."""
    if level != 1:
        raise ValueError(f"the ECU has SecurityAccess level 1 only, not {level}")
    return bench_key(seed)


_FORMATS = {"u8": ">B", "u16": ">H", "u32": ">L", "f32": ">f"}


@dataclass(frozen=True)
class Did:
    """One data identifier of the ECU."""

    id: int
    name: str
    type: str
    length: int
    group: str
    writable: bool
    unit: str
    min: Optional[float]
    max: Optional[float]
    values: tuple[str, ...]
    text: str


def dids() -> list[Did]:
    """Every data identifier, in the file's order."""
    return [Did(*row[:9], tuple(row[9]), row[10]) for row in _native.dids()]


def did(name: str) -> int:
    """The identifier of a DID's name (case-insensitive); KeyError naming it."""
    for d in dids():
        if d.name.lower() == name.lower():
            return d.id
    raise KeyError(f"no data identifier named {name!r}")


def dtcs() -> dict[int, tuple[str, str, str]]:
    """The ECU's DTCs by their three-byte number: (SAE J2012 code, name, text)."""
    return {n: (code, name, text) for n, code, name, text in _native.dtcs()}


class _Codec:
    """A udsoncan DidCodec for one of the ECU's DIDs."""

    def __init__(self, d: Did):
        self.d = d

    def encode(self, value: Any) -> bytes:
        d = self.d
        if d.type == "ascii":
            raw = value.encode("ascii") if isinstance(value, str) else bytes(value)
            if len(raw) > d.length:
                raise ValueError(f"{d.name}: {len(raw)} characters, the DID holds {d.length}")
            return raw.ljust(d.length, b" ")
        if d.type == "bytes":
            raw = bytes(value)
            if len(raw) != d.length:
                raise ValueError(f"{d.name}: {len(raw)} bytes, the DID is {d.length}")
            return raw
        if isinstance(value, str):
            if value not in d.values:
                raise ValueError(f"{d.name}: {value!r} is none of {', '.join(d.values)}")
            value = d.values.index(value)
        return struct.pack(_FORMATS[d.type], value)

    def decode(self, payload: bytes) -> Any:
        d = self.d
        if d.type == "ascii":
            return payload.decode("ascii", errors="replace").rstrip(" ")
        if d.type == "bytes":
            return bytes(payload)
        (v,) = struct.unpack(_FORMATS[d.type], payload)
        if d.values and isinstance(v, int) and v < len(d.values):
            return d.values[v]
        return v

    def __len__(self) -> int:
        return self.d.length


def data_identifiers() -> dict[int, Any]:
    """udsoncan's `data_identifiers` configuration: a codec per DID."""
    import udsoncan

    class Codec(_Codec, udsoncan.DidCodec):
        pass

    return {d.id: Codec(d) for d in dids()}


def client_config(**overrides: Any) -> dict[str, Any]:
    """udsoncan's default client configuration with the ECU's DIDs (and
    `overrides`, e.g. `request_timeout=2`)."""
    import udsoncan

    cfg = dict(udsoncan.configs.default_client_config)
    cfg["data_identifiers"] = data_identifiers()
    cfg["extended_data_size"] = EXTENDED_DATA_SIZE
    cfg["security_algo"] = security_algo
    cfg.update(overrides)
    return cfg
