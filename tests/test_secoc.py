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


# The secured frames of the rig (authentic ID -> (its PDU's ID, its sender's key)).
SECURED = {0x100: (0x110, "driver"), 0x200: (0x220, "ecu"), 0x201: (0x221, "ecu"), 0x302: (0x312, "plant")}
SYNC_ID = 0x0C0


def candump(path):
    """(id, bytes) of each candump line, in order."""
    out = []
    for line in path.read_text().splitlines():
        _, _, frame = line.split()
        i, d = frame.split("#")
        out.append((int(i, 16), bytes.fromhex(d)))
    return out


def test_a_secured_traces_macs_are_the_independent_authenticators(hev, tmp_path):
    """`hev run synergy --keys` (the in-process rig secured): every sync and
    every cryptographic PDU in its candump trace verified here, with
    Python's CMAC and this file's own freshness rebuild (the receiver's:
    the sync's trip and reset, the reset flag naming this, the next or the
    last cycle, the message counter's high bits from the sender's last)."""
    import subprocess
    import tomllib

    keys_file = tmp_path / "keys.toml"
    subprocess.run([hev, "keys", "new", str(keys_file)], check=True, capture_output=True)
    keys = {k: bytes.fromhex(v) for k, v in tomllib.loads(keys_file.read_text()).items()}
    r = subprocess.run([hev, "run", "synergy", "--keys", str(keys_file), "--log", "--series", "none",
                        "--out", str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert not any(k.hex() in r.stdout + r.stderr for k in keys.values()), "a key in the output"
    frames = candump(tmp_path / "synergy.log")
    assert not any(k.hex() in (tmp_path / "synergy.log").read_text() for k in keys.values())
    cycle = None
    last = {}  # authentic ID -> (trip, reset, message) last verified
    held = {}
    verified = syncs = 0
    for i, d in frames:
        if i == SYNC_ID:
            trip, reset = int.from_bytes(d[0:2], "little"), int.from_bytes(d[2:5], "little")
            fv = freshness(trip, reset, 0)
            mac = openssl_cmac(keys["ecu"], SYNC_ID.to_bytes(2, "big") + d[:5] + fv.to_bytes(8, "big"))
            assert mac[:3] == d[5:8], (trip, reset)
            assert cycle is None or (trip, reset) > cycle
            cycle, syncs = (trip, reset), syncs + 1
        elif i in SECURED:
            held[i] = d
        else:
            a = next((a for a, (p, _) in SECURED.items() if p == i), None)
            if a is None:
                continue
            frame = held.pop(a)
            assert d[0] == frame[1] & 0x0F, "the link: the authentic frame's E2E counter"
            assert d[5:] == bytes(3)
            key = keys[SECURED[a][1]]
            trip, latest = cycle
            flag, low = d[1] & 3, d[1] >> 2
            reset = next(r for r in (latest, latest + 1, latest - 1) if r & 3 == flag)
            t, r_, m = last.get(a, (None, None, None))
            if (t, r_) == (trip, reset):
                message = (m & ~0x3F) | low if low > (m & 0x3F) else ((m & ~0x3F) + 0x40) | low
            else:
                message = low
            fv = freshness(trip, reset, message)
            mac = openssl_cmac(key, a.to_bytes(2, "big") + frame + fv.to_bytes(8, "big"))
            assert mac[:3] == d[2:5], (hex(a), trip, reset, message)
            # and a single flipped bit of the frame would not have verified
            bad = bytes([frame[0], frame[1], frame[2] ^ 1]) + frame[3:]
            assert openssl_cmac(key, a.to_bytes(2, "big") + bad + fv.to_bytes(8, "big"))[:3] != d[2:5]
            last[a] = (trip, reset, message)
            verified += 1
    # synergy runs 40 s: a sync a second; 10 ms commands and battery frames,
    # 20 ms driver frames, each with its PDU (the plant's and the driver's
    # from the first sync they took)
    assert syncs == 40, syncs
    assert verified > 4000 * 3 + 2000 - 10, verified
