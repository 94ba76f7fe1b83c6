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
        "csv": "253325b1862628f6d00837bb95907feb168e1124677ebb58f60e2b2bfb2543c1",
        "log": "d4607c6dd3cb07adee60e20ba74041fc68f6407a9abdb3b8f467f129588885cb",
    },
    "recharge": {
        "csv": "26ad8dd502b33a436ae4f684a5956c0b80aae0b35b978bd05ed10b6fbe580a08",
        "log": "651796e28cb1ed679a44fe672790f370332d2e97947a44c1dbf0ad123e131e89",
    },
    "synergy": {
        "csv": "cf26e2ecbd0ffee0090e5e16deff216145dd59e30b2b7723e1e6fca8341e6d28",
        "log": "f7ca0b80e3841e0243516d4c207940ecac25edb75de46cc8fb0903df563f1f57",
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
