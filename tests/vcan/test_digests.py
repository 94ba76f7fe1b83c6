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
        "csv": "e95c39b805ec924cde70775ef8c83a2242213a48e331915a57100f9cae42a4b8",
        "log": "b9ddeca48e7f9dae3a8ad1ec41af45741c3332552aa50617919073cfc17b3928",
    },
    "recharge": {
        "csv": "a5fbb1bb30696ed9c58857310cf38656dbf7bccf65e060997b18934a9e0f2cc5",
        "log": "00b73e347b378b29a9d321dd7614132c1f0732aed2b482e1eeff368896f54f05",
    },
    "synergy": {
        "csv": "8ba88293c72752bdeebe7319c66439e5ca35cb708194014f294eafff742dffe5",
        "log": "3330c0600332cb3d95a389bca36fc01afa0933689536a70358eb12de093a2e63",
    },
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_lockstep_run_is_byte_identical(name, tmp_path):
    ecu = ecu_proc(tmp_path, "--lockstep")
    trace, out_csv = tmp_path / f"{name}.log", tmp_path / f"{name}.csv"
    r = subprocess.run([str(HEV), "plant", name, "--can", CHANNEL, "--lockstep", "--log", str(trace), "--csv", str(out_csv)],
                       capture_output=True, text=True, timeout=600)
    stop(ecu)
    assert r.returncode == 0, r.stderr
    assert " 0 ticks unanswered" in r.stdout, r.stdout
    got = {"csv": hashlib.sha256(out_csv.read_bytes()).hexdigest(), "log": hashlib.sha256(trace.read_bytes()).hexdigest()}
    assert got == PINNED[name], f"{name} changed: {got}"
