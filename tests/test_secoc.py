"""SecOC's authenticator (#31) against an independent implementation:
Python's `cryptography` (OpenSSL's AES-CMAC). The RFC 4493 examples through
both, then secured PDUs (profile 1: the payload, the freshness value's low
byte, the CMAC's leftmost 3 bytes) whose data to authenticator this file
builds itself from the layout in protocol/src/secoc.rs: data ID (2 bytes,
big-endian), authentic payload, the 64-bit freshness value (big-endian:
trip 16 bits, reset 20, message 26, the reset flag 2)."""
import random

from cryptography.hazmat.primitives.ciphers import algorithms
from cryptography.hazmat.primitives.cmac import CMAC

from hevrig import _native

RFC_KEY = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")
RFC_MESSAGE = bytes.fromhex(
    "6bc1bee22e409f96e93d7e117393172aae2d8a571e03ac9c9eb76fac45af8e51"
    "30c81c46a35ce411e5fbc1191a0a52eff69f2445df4f9b17ad2b417be66c3710"
)
RFC_TAGS = {
    0: "bb1d6929e95937287fa37d129b756746",
    16: "070a16b46b4d4144f79bdd9dd04a287c",
    40: "dfa66747de9ae63030ca32611497c827",
    64: "51f0bebf7e3b9d92fc49741779363cfe",
}


def openssl_cmac(key, message):
    c = CMAC(algorithms.AES(key))
    c.update(message)
    return c.finalize()


def test_the_rfc_4493_examples_through_both():
    for n, tag in RFC_TAGS.items():
        m = RFC_MESSAGE[:n]
        assert openssl_cmac(RFC_KEY, m).hex() == tag, n
        assert _native.aes_cmac(RFC_KEY, m).hex() == tag, n


def freshness(trip, reset, message):
    return (trip << 48) | (reset << 28) | (message << 2) | (reset & 3)


def test_secured_pdus_are_the_independent_authenticators():
    rng = random.Random(31)
    for _ in range(500):
        key = rng.randbytes(16)
        data_id = rng.randrange(1 << 16)
        trip, reset, message = rng.randrange(1 << 16), rng.randrange(1 << 20), rng.randrange(1 << 26)
        payload = rng.randbytes(rng.randrange(9))
        fv = freshness(trip, reset, message)
        mac = openssl_cmac(key, data_id.to_bytes(2, "big") + payload + fv.to_bytes(8, "big"))
        want = payload + bytes([fv & 0xFF]) + mac[:3]
        got = _native.secoc_secure(key, data_id, trip, reset, message, payload)
        assert got == want, (key.hex(), data_id, trip, reset, message, payload.hex())


def test_a_bad_key_or_counter_is_refused_naming_it():
    import pytest
    import hevrig

    with pytest.raises(hevrig.ParameterError, match="16 bytes, not 15"):
        _native.aes_cmac(bytes(15), b"")
    with pytest.raises(hevrig.ParameterError, match="reset"):
        _native.secoc_secure(bytes(16), 1, 1, 1 << 20, 0, b"")
    with pytest.raises(hevrig.ParameterError, match="Length"):
        _native.secoc_secure(bytes(16), 1, 1, 1, 0, bytes(9))
