"""Behaviour pinned byte for byte on the bus (tests/pins.py): the SHA-256 of
each paper run's candump trace and CSV from `hev plant --lockstep` against
`hev ecu --lockstep` on vcan0 (two processes, real SocketCAN).

Lockstep is deterministic: the trace's timestamps are simulated time, and
the order of frames is fixed by the sync handshake. The traces are the
in-process bus's with the handshake (`hev run --log --handshake`, held to
the same digests by tests/test_digests.py), and the CSVs the in-process
run's: the ECU answers the sync after its other frames and stamps what it
receives at the tick the frames belong to, as the in-process bus does.
"""
import hashlib
import subprocess

import pytest

from conftest import CHANNEL, HEV
from pins import PAPER, T0
from test_rig import ecu_proc, stop


@pytest.mark.parametrize("name", sorted(PAPER))
def test_lockstep_run_is_byte_identical(name, tmp_path):
    ecu = ecu_proc(tmp_path, "--lockstep")
    trace, out_csv = tmp_path / f"{name}.log", tmp_path / f"{name}.csv"
    r = subprocess.run([str(HEV), "plant", name, "--can", CHANNEL, "--lockstep", "--t0", str(T0), "--log", str(trace),
                        "--csv", str(out_csv)],
                       capture_output=True, text=True, timeout=600)
    stop(ecu)
    assert r.returncode == 0, r.stderr
    assert " 0 ticks unanswered" in r.stdout, r.stdout
    got = {"csv": hashlib.sha256(out_csv.read_bytes()).hexdigest(), "log": hashlib.sha256(trace.read_bytes()).hexdigest()}
    assert got == {"csv": PAPER[name]["csv"], "log": PAPER[name]["lockstep_log"]}, f"{name} changed: {got}"
