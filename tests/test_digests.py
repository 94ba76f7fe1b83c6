"""Behaviour pinned byte for byte: the SHA-256 of each paper run's candump
trace and CSV from `hev run` (ECU + plant on the in-process bus).

A refactoring must leave these unchanged. A change that is meant to move
results (physics, calibration, frame layout) updates the digests in the same
commit and says why in its message.
"""
import hashlib
import subprocess

import pytest

PINNED = {
    "engine-drive": {
        "csv": "b2161bb9b8b62b5084023cf50d18cb98caada9d5aa93e8ecbef0775d2c52b2d4",
        "log": "a0728140df68af07ad5a24c8a8eb2a926979f8f77d2f923b735a3a879213602d",
    },
    "recharge": {
        "csv": "cbe3f008c165b31b4ebf7b4fdc18f670231ad4473b64285f26d8108fe64d6f27",
        "log": "c4a6997991df4e6666a85debd332fa1151e824285a8b9336b2ca7b26210814a5",
    },
    "synergy": {
        "csv": "f1724f09ad064bebc3fe5c610de5166abf655ba919f03abdd045632f9e098dd9",
        "log": "9dee557496472e2e1b2a92b044d9bda8dbec88bec8b0cfd60bb0a14fe91cad0e",
    },
}


def sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def runs(hev, tmp_path_factory):
    out = tmp_path_factory.mktemp("pinned")
    subprocess.run([hev, "run", "all", "--out", str(out), "--log"], check=True, capture_output=True)
    return out


@pytest.mark.parametrize("name", sorted(PINNED))
@pytest.mark.parametrize("kind", ["csv", "log"])
def test_paper_run_is_byte_identical(runs, name, kind):
    assert sha256(runs / f"{name}.{kind}") == PINNED[name][kind], f"{name}.{kind} changed"
