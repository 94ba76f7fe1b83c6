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
        "csv": "e39de4c0e92a59d6a57e3e3d651d8da65e9acd0cf71d5dd7c70ea61895ca4259",
        "log": "3fb5343c98cb71f49b2f39ce519152a554343f3b4f49c3d46540e8bba062f2a2",
    },
    "recharge": {
        "csv": "3e7e71c2b1734fdf17e18fad96ff141aff6a7a8d557764706ce51014bdc53453",
        "log": "52e608dffc89f58ad32cd75bdcf49a9e60843de5e146f8b78d740d6204747974",
    },
    "synergy": {
        "csv": "fb64ef178446a6d8a7e6c9d55c99433f905ffa83e63f4958cc4357e2174dc6f1",
        "log": "afde6c0d8ad4bb8cf9fe8f4446a73e6cd4d216433e540f5113514da24d9eac45",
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
