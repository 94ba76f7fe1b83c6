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
        "log": "96cc158427ff935b3ea6869ad574ad718776a3cfabb17bfe6712d8a09c91913e",
    },
    "recharge": {
        "csv": "3102d60f8f9bccbab1085c0dc76e7cb63bf0b4956e00a02fd049c04728d293ba",
        "log": "fd686c9c87f2fe2367bc07c4249a8caa3f4afaf0ccf1b43172c16c7b77f4a953",
    },
    "synergy": {
        "csv": "b44bab72d825e0bb4e6ad762b44e51a6e02a00e2a7468aac1cbd38873bd8a9dd",
        "log": "a816c97c96893f84db1957fb71cdd019f68fa6a9569f02f08c81d519fe131994",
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
