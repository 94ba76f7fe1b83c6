"""Floods on vcan0 against the two processes, `hev ecu` and `hev plant`
(in lockstep, the plant driving an engine-drive scenario in ICE_ONLY, both
under SCHED_FIFO). Lockstep, so that what is judged is the bus and the
nodes' filters, not how much CPU an emulated guest on a loaded host gets:
in real time under `stress-ng` beside the VM, the guest's nodes were
starved past their 30 ms timeouts with or without a flood.

- foreign traffic at full rate never reaches their receive queues: the
  kernel's acceptance filters from the DBC's receivers drop it, so the ECU
  holds its mode with no DTC and neither process loses a frame;
- a flood of the ECU's own input ID with bad CRCs gives the safe state while
  it lasts, then recovery.

Times are the kernel's receive timestamps (python-can's `Message.timestamp`,
wall clock), so a watcher that lags under the flood still places each frame
where it was."""
import contextlib
import json
import re
import signal
import subprocess
import threading
import time

import can

from conftest import CHANNEL, DB, HEV

SCENARIO = ('name = "flood"\nduration_s = 3600.0\ninitial_soc_pct = 20.0\nmode_request = "AUTO"\n'
            'throttle = [[0.0, 30.0]]\ngrade_pct = 0.0\nwind_speed_mps = 0.0\n')
RT = ["--rt-priority", "50"]
# The bench's layout: the real-time nodes on one CPU, the traffic generator
# on the other. vcan delivers a frame in the sender's softirq, so the
# flood's kernel work stays on the generator's CPU, as a CAN controller's
# filter banks keep foreign traffic off an ECU's core.
NODES_CPU = ["taskset", "-c", "1"]
FLOOD_CPU = ["taskset", "-c", "0"]


class Watch:
    """The ECU's commands and status, on a socket filtered to them."""

    def __init__(self):
        self.bus = can.interface.Bus(interface="socketcan", channel=CHANNEL,
                                     can_filters=[{"can_id": 0x200, "can_mask": 0x7FF, "extended": False},
                                                  {"can_id": 0x210, "can_mask": 0x7FF, "extended": False}])
        self.rx, self.lock, self.stop = [], threading.Lock(), threading.Event()
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self):
        while not self.stop.is_set():
            m = self.bus.recv(0.1)
            if m is not None:
                d = DB.get_message_by_frame_id(m.arbitration_id).decode(m.data, decode_choices=True)
                with self.lock:
                    self.rx.append((m.timestamp, m.arbitration_id, d))

    def modes(self, t0, t1):
        with self.lock:
            return [str(d["CmdActiveMode"]) for t, i, d in self.rx if i == 0x200 and t0 <= t <= t1]

    def status(self, t0, t1):
        with self.lock:
            return [d for t, i, d in self.rx if i == 0x210 and t0 <= t <= t1]

    def wait_mode(self, mode, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            with self.lock:
                last = [str(d["CmdActiveMode"]) for _, i, d in self.rx[-5:] if i == 0x200]
            if last and last[-1] == mode:
                return
            time.sleep(0.01)
        raise AssertionError(f"no {mode}: last {self.modes(0, time.time())[-5:]}")

    def close(self):
        self.stop.set()
        self.t.join(1)
        self.bus.shutdown()


def bus_frames():
    """Frames vcan0 has carried (the kernel's packet counter)."""
    out = subprocess.run(["ip", "-s", "-j", "link", "show", CHANNEL], capture_output=True, text=True, check=True)
    return json.loads(out.stdout)[0]["stats64"]["tx"]["packets"]


def flood(seconds, *args, extra=None):
    """One cangen at full rate (no gap) for `seconds`, without pauses (a
    pause longer than the ECU's recovery debounce would let it recover);
    `extra` runs a second cangen beside it. Returns the frames/s the bus
    carried meanwhile, from the kernel's
    counter (the nodes' own traffic, some 1,100 frames/s, included), and
    the wall time the generators were started."""
    n0, t0 = bus_frames(), time.monotonic()
    started = time.time()
    gens = [subprocess.Popen([*FLOOD_CPU, "cangen", CHANNEL, "-g", "0", *a]) for a in [args, extra] if a is not None]
    try:
        time.sleep(seconds)  # the flood's length, not a wait for state
    finally:
        for g in gens:
            g.terminate()
            g.wait(5)
    return (bus_frames() - n0) / (time.monotonic() - t0), started


@contextlib.contextmanager
def running(tmp_path):
    """`hev ecu` and `hev plant` in lockstep (SCHED_FIFO), the watcher, the
    car in ICE_ONLY. Yields a function that stops both with SIGINT (each
    prints its report) and returns their outputs."""
    scen = tmp_path / "flood.toml"
    scen.write_text(SCENARIO)
    w = Watch()
    ecu = subprocess.Popen([*NODES_CPU, str(HEV), "ecu", "--can", CHANNEL, "--storage", str(tmp_path / "nvm"), *RT,
                            "--lockstep"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    plant = subprocess.Popen([*NODES_CPU, str(HEV), "plant", str(scen), "--can", CHANNEL, *RT, "--lockstep"],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def stop():
        outs = []
        for p in (plant, ecu):
            p.send_signal(signal.SIGINT)
            out, err = p.communicate(timeout=30)
            assert p.returncode == 0, err
            outs.append(out)
        return outs[1], outs[0]

    try:
        w.wait_mode("ICE_ONLY", timeout=10)
        yield w, stop
    finally:
        for p in (ecu, plant):
            if p.poll() is None:
                p.kill()
                p.communicate(timeout=10)
        w.close()


def frames_per_tick(node, also=()):
    """Frames a node reads in 10 ms, by the DBC's receivers and cycle times."""
    return sum(10 / m.cycle_time for m in DB.messages
               if m.cycle_time and (any(node in s.receivers for s in m.signals) or m.name in also))


def drops(out):
    m = re.search(r"(\d+) dropped by the kernel", out)
    assert m, out
    return int(m.group(1))


def test_a_foreign_flood_leaves_the_ecu_in_its_mode_with_nothing_dropped(tmp_path):
    with running(tmp_path) as (w, stop):
        t0 = time.time()
        # a foreign 11-bit ID and random 29-bit IDs, 10 s at full rate, at once
        rate, _ = flood(10, "-I", "555", "-L", "8", "-D", "r", extra=["-e", "-I", "r", "-L", "8", "-D", "r"])
        t1 = time.time()
        e_out, p_out = stop()
    modes, status = w.modes(t0, t1), w.status(t0, t1)
    faults = sorted({k for st in status for k, v in st.items() if k.startswith("Fault") and v == 1})
    print(f"flood: {rate:.0f} frames/s on the bus for {t1 - t0:.1f} s; ECU sent {len(modes)} commands; faults {faults}")
    print(e_out, p_out)
    assert len(modes) > 100, f"the loop ran through it: {len(modes)} commands"
    assert set(modes) == {"ICE_ONLY"}, (sorted(set(modes)), faults)
    assert status and all(s["MilOn"] == 0 and s["DtcCount"] == 0 and s["RxOverrunCount"] == 0 for s in status), faults
    assert drops(e_out) == 0 and drops(p_out) == 0, (e_out, p_out)
    # the filters let through only what each node reads (by the DBC), none of the flood
    steps, e_in = map(int, re.search(r"(\d+) steps, (\d+) frames in", e_out).groups())
    p_in = int(re.search(r"(\d+) in, ", p_out).group(1))
    assert e_in <= 1.1 * steps * frames_per_tick("ECU") + 50, (e_in, steps, frames_per_tick("ECU"))
    assert p_in <= 1.1 * steps * frames_per_tick("PLANT", ["DRIVER_Command"]) + 50, (p_in, steps)


def test_a_flood_of_the_ecus_own_inputs_with_bad_crcs_gives_safe_then_recovery(tmp_path):
    with running(tmp_path) as (w, stop):
        # PLANT_Engine's ID with random bytes: CRCs that fail
        rate, started = flood(2, "-I", "300", "-L", "8", "-D", "r")
        t1 = time.time()
        print(f"bad-CRC flood: {rate:.0f} frames/s for {t1 - started:.1f} s")
        # the first bad frame refuses PLANT_Engine: SAFE, with the E2E fault
        # (whether it stays SAFE for the whole flood depends on cangen never
        # pausing longer than the recovery debounce, which a loaded host does
        # not promise; recovery once it has stopped does not)
        assert "SAFE" in w.modes(started, t1 + 0.5), sorted(set(w.modes(started, t1 + 0.5)))
        assert any(s["FaultPlantE2e"] == 1 for s in w.status(started, t1 + 0.5))
        w.wait_mode("ICE_ONLY", timeout=10)
        stop()
