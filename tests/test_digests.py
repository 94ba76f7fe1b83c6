"""Behaviour pinned byte for byte (tests/pins.py): each paper run's candump
trace and CSV from `hev run` (ECU + plant on the in-process bus), and with
`--handshake` the traces of the two-process lockstep on vcan0, which
tests/vcan holds to the same digests: the in-process bus and the real one
carry the same frames, bytes and timestamps. UDDS, whole, too.
"""
import hashlib
import subprocess

import pytest

from pins import PAPER, T0, UDDS


def sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def runs(hev, tmp_path_factory):
    out = tmp_path_factory.mktemp("pinned")
    # a fixed start time: the default (now) would change every run's bytes
    subprocess.run([hev, "run", "all", "--out", str(out), "--log", "--t0", str(T0)], check=True, capture_output=True)
    return out


@pytest.fixture(scope="module")
def handshake_runs(hev, tmp_path_factory):
    out = tmp_path_factory.mktemp("handshake")
    for name in [*PAPER, "udds"]:
        subprocess.run([hev, "run", name, "--out", str(out), "--log", "--handshake", "--t0", str(T0)], check=True,
                       capture_output=True)
    return out


@pytest.mark.parametrize("name", sorted(PAPER))
@pytest.mark.parametrize("kind", ["csv", "log"])
def test_paper_run_is_byte_identical(runs, name, kind):
    assert sha256(runs / f"{name}.{kind}") == PAPER[name][kind], f"{name}.{kind} changed"


@pytest.mark.parametrize("name", sorted(PAPER))
def test_with_the_handshake_the_in_process_trace_is_the_lockstep_bus(handshake_runs, name):
    assert sha256(handshake_runs / f"{name}.log") == PAPER[name]["lockstep_log"], f"{name}.log changed"
    assert sha256(handshake_runs / f"{name}.csv") == PAPER[name]["csv"], "the handshake changed the run"


def test_udds_with_the_handshake_is_pinned(handshake_runs):
    assert sha256(handshake_runs / "udds.log") == UDDS["lockstep_log"], "udds.log changed"
    assert sha256(handshake_runs / "udds.csv") == UDDS["csv"], "udds.csv changed"
