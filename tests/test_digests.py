"""Behaviour pinned byte for byte: the SHA-256 of each paper run's candump
trace and CSV from `hev run` (ECU + plant on the in-process bus).

A refactoring must leave these unchanged. A change that is meant to move
results (physics, calibration, frame layout) updates the digests in the same
commit and says why in its message.
"""
import hashlib
import subprocess

import pytest

T0 = 1765000000  # 2025-12-06 05:46:40 UTC

PINNED = {
    "engine-drive": {
        "csv": "1b3e6e5f6c340d973c1baf4a267114d945c259e815269f390e9eeb4c601b077d",
        "log": "826bf397ac3a330aaa5831238106bcdeb81cca27e32488ae01b81d2fbed4c698",
    },
    "recharge": {
        "csv": "3102d60f8f9bccbab1085c0dc76e7cb63bf0b4956e00a02fd049c04728d293ba",
        "log": "3b8a39e233d0260330b65869ab72db44351f7ce552029c831fe5e905a2cdfe6a",
    },
    "synergy": {
        "csv": "b44bab72d825e0bb4e6ad762b44e51a6e02a00e2a7468aac1cbd38873bd8a9dd",
        "log": "159b4cb5ea1878f883465414f9d28ecba6044f59add0d69d4b83841c5296223e",
    },
}


def sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def runs(hev, tmp_path_factory):
    out = tmp_path_factory.mktemp("pinned")
    # a fixed start time: the default (now) would change every run's bytes
    subprocess.run([hev, "run", "all", "--out", str(out), "--log", "--t0", str(T0)], check=True, capture_output=True)
    return out


@pytest.mark.parametrize("name", sorted(PINNED))
@pytest.mark.parametrize("kind", ["csv", "log"])
def test_paper_run_is_byte_identical(runs, name, kind):
    assert sha256(runs / f"{name}.{kind}") == PINNED[name][kind], f"{name}.{kind} changed"
