"""Tests on a real SocketCAN bus (vcan0): run by `ci/vcan-vm`, on real vcan
or in the VM. They never skip: without vcan0 they fail."""
import os
import pathlib
import subprocess
import sys
import threading
import time

import can
import cantools
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))
import p11  # noqa: E402,F401
from restbus import Restbus  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
HEV = ROOT / "target" / "release" / "hev"
DB = cantools.database.load_file(str(ROOT / "dbc" / "hev.dbc"), strict=True)
CHANNEL = os.environ.get("HEV_CAN", "vcan0")


def wait_ready(p, ready="hev ecu: ready"):
    """Reads the process's stderr (a text pipe) up to its ready line: the
    ECU prints it once its socket and filters are set up. Fails with what it
    printed if it exits first; kills it after 60 s without the line. What
    it prints after that line is passed on to this test's output by a
    thread (shown with a failure): a pipe nobody reads fills, and the
    process's next line would then block its 10 ms task."""
    timer = threading.Timer(60, p.kill)
    timer.start()
    seen = []
    try:
        for line in p.stderr:
            seen.append(line)
            if line.startswith(ready):
                threading.Thread(target=_pass_on, args=(p.stderr,), daemon=True).start()
                return
    finally:
        timer.cancel()
    pytest.fail(f"exited (status {p.wait()}) before it was ready: {''.join(seen)}")


def _pass_on(stream):
    for line in stream:
        sys.stdout.write(line)


def open_bus(ids=None):
    """A python-can socket on vcan0; with `ids`, the kernel passes it only
    those standard IDs (a filter on the socket, so that a flood of other
    frames cannot fill its receive queue)."""
    filters = None if ids is None else [{"can_id": i, "can_mask": 0x7FF, "extended": False} for i in ids]
    try:
        return can.interface.Bus(interface="socketcan", channel=CHANNEL, receive_own_messages=False,
                                 can_filters=filters)
    except Exception as e:  # noqa: BLE001
        pytest.fail(f"no SocketCAN interface {CHANNEL} ({e}): run these tests with ci/vcan-vm")


@pytest.fixture
def bus():
    b = open_bus()
    yield b
    b.shutdown()


def start_ecu(tmp_path, *args):
    if not HEV.exists():
        pytest.fail(f"{HEV} is not built: cargo build --release -p hev")
    # The firmware runs on its own chip: here a real-time process, so that
    # the rest of the (emulated, loaded) machine does not stall its 10 ms task.
    rt = ["--rt-priority", "20"] if os.geteuid() == 0 else []
    p = subprocess.Popen([str(HEV), "ecu", "--can", CHANNEL, "--storage", str(tmp_path / "nvm"), *rt, *args],
                         stderr=subprocess.PIPE, text=True)
    wait_ready(p)
    return p


@pytest.fixture
def ecu(tmp_path):
    p = start_ecu(tmp_path)
    yield p
    p.terminate()
    p.wait(5)


@pytest.fixture
def restbus(bus, ecu):
    """The restbus in real time against the ECU on the wall clock: for the
    checks of reaction times."""
    r = Restbus(bus)
    yield r
    r.close()
    assert r.error is None, r.error
    assert ecu.poll() is None, "the ECU died"


@pytest.fixture
def lockstep_restbus(bus, tmp_path):
    """The restbus in lockstep against `hev ecu --lockstep`: each tick's
    frames, PLANT_Sync, then the ECU's answer. For the checks of states: a
    loaded machine (the TCG guest beside stress-ng, where the python sender
    was starved past the ECU's 30 ms timeouts) slows them but cannot change
    what the ECU sees; timeouts are simulated seconds."""
    ecu = start_ecu(tmp_path, "--lockstep")
    r = Restbus(bus, lockstep=True)
    yield r
    r.close()
    assert ecu.poll() is None, "the ECU died"
    ecu.terminate()
    ecu.wait(5)
    assert r.error is None, r.error
    assert r.unanswered == 0, r.account()
    print(r.account(), r.ack_stats())


def rss_kib(pid):
    """A process's resident memory, KiB (None once it is gone)."""
    try:
        for line in open(f"/proc/{pid}/status"):
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


class RssSampler:
    """Samples processes' resident memory every 0.2 s while a run goes on:
    `growth_kib(name)` is how much it grew after the first quarter of the
    run (what a process that keeps each tick's data gains; start-up and the
    first frames' buffers are left out)."""

    def __init__(self, **pids):
        self.pids, self.samples = pids, {name: [] for name in pids}
        self.stop = threading.Event()
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self):
        while not self.stop.wait(0.2):
            for name, pid in self.pids.items():
                kib = rss_kib(pid)
                if kib is not None:
                    self.samples[name].append(kib)

    def close(self):
        self.stop.set()
        self.t.join()

    def growth_kib(self, name):
        s = self.samples[name]
        assert len(s) >= 8, f"{name}: {len(s)} memory samples"
        return max(s[len(s) // 4:]) - s[len(s) // 4]

