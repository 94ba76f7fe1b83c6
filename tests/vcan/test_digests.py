"""Behaviour pinned byte for byte on the bus: the SHA-256 of each paper
run's candump trace and CSV from `hev plant --lockstep` against
`hev ecu --lockstep` on vcan0 (two processes, real SocketCAN).

Lockstep is deterministic: the trace's timestamps are simulated time, and
the order of frames is fixed by the sync handshake. The CSVs are the
in-process run's byte for byte (the same digests as tests/test_digests.py):
the ECU answers the sync after its other frames and stamps what it receives
at the tick the frames belong to, as the in-process bus does. A refactoring leaves
these unchanged; a change meant to move results updates them in the same
commit and says why.
"""
import hashlib
import subprocess

import pytest

from conftest import CHANNEL, HEV
from test_rig import ecu_proc, stop


def _in_process_pins():
    """tests/test_digests.py's PINNED (loaded by path: it has this module's name)."""
    import importlib.util  # noqa: PLC0415
    import pathlib  # noqa: PLC0415

    path = pathlib.Path(__file__).resolve().parents[1] / "test_digests.py"
    spec = importlib.util.spec_from_file_location("in_process_digests", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.PINNED


PINNED = {
    "engine-drive": {
        "csv": "1b3e6e5f6c340d973c1baf4a267114d945c259e815269f390e9eeb4c601b077d",
        "log": "bc1329bc817a064e0bc155896c7533ecada843c9430b0a781bfc0be55b912b7a",
    },
    "recharge": {
        "csv": "3102d60f8f9bccbab1085c0dc76e7cb63bf0b4956e00a02fd049c04728d293ba",
        "log": "395e752d7032d71043c7d860a99748380a6f4222a5becef502d3678924bf5919",
    },
    "synergy": {
        "csv": "b44bab72d825e0bb4e6ad762b44e51a6e02a00e2a7468aac1cbd38873bd8a9dd",
        "log": "8d0516abe3a1abe66a1dc3466ffb95c4ad4fb84c8d5e45cc88bb110843f5beec",
    },
}


def test_the_lockstep_csvs_are_the_in_process_ones():
    assert {n: d["csv"] for n, d in PINNED.items()} == {n: d["csv"] for n, d in _in_process_pins().items()}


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
