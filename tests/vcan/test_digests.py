"""Behaviour pinned byte for byte on the bus: the SHA-256 of each paper
run's candump trace and CSV from `hev plant --lockstep` against
`hev ecu --lockstep` on vcan0 (two processes, real SocketCAN).

Lockstep is deterministic: the trace's timestamps are simulated time, and
the order of frames is fixed by the sync handshake. A refactoring leaves
these unchanged; a change meant to move results updates them in the same
commit and says why.
"""
import hashlib
import subprocess

import pytest

from conftest import CHANNEL, HEV
from test_rig import ecu_proc, stop

PINNED = {
    "engine-drive": {
        "csv": "9c68fdba3506b382d0da8efadcf306bbc1398c71337a931bb111669f0d6214be",
        "log": "b6f78b7dd3fb3fd616a045b5dd389003f30d73b35ec6126edf37ec5eba482a32",
    },
    "recharge": {
        "csv": "db03fe58632d253b8f704da0a432c6b5a3bd9452f90ab4c782321714f61e2b87",
        "log": "7a3bd98e5744472503a9765e0a237d3359edf82f7e73f9ee05591a2d9baf7119",
    },
    "synergy": {
        "csv": "5b66d581de674b63bfb951c0b64d0f6abfd038c3ee06216dead51b121a071dce",
        "log": "f9eb72f485c1c23e845d5df0da167a4d0a4513b94189ebe1d4bf1e0b605c465b",
    },
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_lockstep_run_is_byte_identical(name, tmp_path):
    ecu = ecu_proc(tmp_path, "--lockstep")
    trace, out_csv = tmp_path / f"{name}.log", tmp_path / f"{name}.csv"
    r = subprocess.run([str(HEV), "plant", name, "--can", CHANNEL, "--lockstep", "--t0", "1765000000", "--log", str(trace),
                        "--csv", str(out_csv)],
                       capture_output=True, text=True, timeout=600)
    stop(ecu)
    assert r.returncode == 0, r.stderr
    assert " 0 ticks unanswered" in r.stdout, r.stdout
    got = {"csv": hashlib.sha256(out_csv.read_bytes()).hexdigest(), "log": hashlib.sha256(trace.read_bytes()).hexdigest()}
    assert got == PINNED[name], f"{name} changed: {got}"
