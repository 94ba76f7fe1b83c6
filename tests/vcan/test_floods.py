"""Floods on vcan0 against the two processes, `hev ecu` and `hev plant`
(real time, the plant driving engine-drive in ICE_ONLY, both under
SCHED_FIFO as a bench runs its real-time nodes):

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
import subprocess
import threading
import time

import can

from conftest import CHANNEL, DB, HEV

SCENARIO = ('name = "flood"\nduration_s = {d}\ninitial_soc_pct = 20.0\nmode_request = "AUTO"\n'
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
def running(tmp_path, duration_s):
    """`hev ecu` and `hev plant` (SCHED_FIFO), the watcher, the car in ICE_ONLY."""
    scen = tmp_path / "flood.toml"
    scen.write_text(SCENARIO.format(d=duration_s))
    w = Watch()
    ecu = subprocess.Popen([*NODES_CPU, str(HEV), "ecu", "--can", CHANNEL, "--storage", str(tmp_path / "nvm"), *RT,
                            "--duration-s", str(duration_s + 2)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    plant = subprocess.Popen([*NODES_CPU, str(HEV), "plant", str(scen), "--can", CHANNEL, *RT], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        w.wait_mode("ICE_ONLY", timeout=5)
        yield w, ecu, plant
    finally:
        for p in (ecu, plant):
            if p.poll() is None:
                p.kill()
                p.communicate(timeout=10)
        w.close()


def drops(out):
    m = re.search(r"(\d+) dropped by the kernel", out)
    assert m, out
    return int(m.group(1))


def test_a_foreign_flood_leaves_the_ecu_in_its_mode_with_nothing_dropped(tmp_path):
    with running(tmp_path, 16) as (w, ecu, plant):
        t0 = time.time()
        before = w.status(0, t0)
        print("before the flood:", [(s["MilOn"], s["DeadlineMissCount"]) for s in before[-3:]])
        # a foreign 11-bit ID and random 29-bit IDs, 10 s at full rate, at once
        rate, _ = flood(10, "-I", "555", "-L", "8", "-D", "r", extra=["-e", "-I", "r", "-L", "8", "-D", "r"])
        t1 = time.time()
        modes, status = w.modes(t0, t1), w.status(t0, t1)
        faults = sorted({k for st in status for k, v in st.items() if k.startswith("Fault") and v == 1})
        misses = max((s["DeadlineMissCount"] for s in status), default=0)
        print(f"flood: {rate:.0f} frames/s on the bus for {t1 - t0:.1f} s; "
              f"ECU sent {len(modes)} commands; faults {faults}; deadline misses {misses}")
        # the 10 ms task ran through it (100 commands a second; at least half
        # arrive even if the watcher lags, as they carry kernel timestamps)
        assert len(modes) > 0.5 * 100 * (t1 - t0), len(modes)
        assert set(modes) == {"ICE_ONLY"}, (sorted(set(modes)), faults)
        # nothing new in the fault memory during the flood: the same DTCs and
        # fault bits as just before it. (In the emulated VM the ECU's first
        # steps after start can overrun the 1 ms budget, cold, and latch
        # FaultDeadlineMiss before any flood; that is compared away here,
        # counted in the print above, and not a flood's doing.)
        assert before, "ECU_Status seen before the flood"
        ref = before[-1]
        keys = ["DtcCount", "DeadlineMissCount", "MilOn"] + [k for k in ref if k.startswith("Fault")]
        changed = [(k, ref[k], s[k]) for s in status for k in keys if s[k] != ref[k]]
        assert status and not changed, changed[:5]
        assert ref["FaultPlantTimeout"] == 0 and ref["FaultPlantE2e"] == 0 and ref["FaultDriverTimeout"] == 0, ref
        e_out, e_err = ecu.communicate(timeout=30)
        p_out, p_err = plant.communicate(timeout=60)
        print(e_out, p_out)
        assert ecu.returncode == 0 and plant.returncode == 0, (e_err, p_err)
        assert drops(e_out) == 0 and drops(p_out) == 0, (e_out, p_out)
        # the filters let through only what each node reads: the ECU's five
        # inputs (some 5 frames a 10 ms step), the plant's ECU frames and
        # the driver's commands (some 3 a tick); none of the flood's
        steps, e_in = map(int, re.search(r"(\d+) steps, (\d+) frames in", e_out).groups())
        p_in = int(re.search(r"(\d+) in, ", p_out).group(1))
        assert e_in <= 6 * steps, (e_in, steps)
        assert p_in <= 4 * 100 * 16, p_in


def test_a_flood_of_the_ecus_own_inputs_with_bad_crcs_gives_safe_then_recovery(tmp_path):
    with running(tmp_path, 12) as (w, _, _):
        t0 = time.time()
        # PLANT_Engine's ID with random bytes: CRCs that fail
        rate, started = flood(2, "-I", "300", "-L", "8", "-D", "r")
        t1 = time.time()
        print(f"bad-CRC flood: {rate:.0f} frames/s for {t1 - t0:.1f} s")
        during = w.modes(started, t1)
        # SAFE within 0.5 s of starting cangen (the first bad frame refuses
        # PLANT_Engine at once; the rest is cangen's start in the emulated
        # VM, about 0.3 s), and SAFE from then on while it lasts
        assert "SAFE" in during, sorted(set(during))
        first = during.index("SAFE")
        print("first SAFE after", first, "commands of", len(during))
        assert first <= 50, f"SAFE only after {first} commands"
        assert set(during[first:]) == {"SAFE"}, during[first:]
        assert any(s["FaultPlantE2e"] == 1 for s in w.status(t0, t1))
        w.wait_mode("ICE_ONLY", timeout=4)
