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
        "csv": "c9bbdb64ab54a88b4b95486efea4f5b7062973fda18cbfe44ed6984909147c01",
        "log": "7eb6291c30c53e7c1aa98c806a9d2d63fd6f5606937322ad3dab3b2de2b80080",
    },
    "recharge": {
        "csv": "5898602d0f9eb7749c9e71e5cbb7e1986b51e381957accd3899a8b1ad48442c5",
        "log": "fead36754e271d1627b9f6972dd590fa6617fd1749aa5c5927ed05e3b6d37eaa",
    },
    "synergy": {
        "csv": "5c4cfa51be4ca5aed2b91d7cbbac2518e019d20676b1843df6301b5bbc04d03e",
        "log": "8ba5e25afa5fc1eabe57843d3db95a28b1928a381ff50ce920b93bfcc480d6f7",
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
