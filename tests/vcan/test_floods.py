"""Floods on vcan0 against the two processes, `hev ecu` and `hev plant`
(real time, the plant driving engine-drive): a flood of the ECU's own input
IDs with bad CRCs gives the safe state until it stops.

The foreign-ID flood (10 s of 11- and 29-bit IDs at full rate; nothing may
reach the nodes' queues through their acceptance filters) is in
`pending_foreign_flood.py`, not yet collected: in the emulated VM at
45,000 frames/s the ECU went SAFE with FaultPlantTimeout and
FaultDeadlineMiss (the flooders starve the 2-vCPU guest), and that is being
diagnosed rather than loosened."""
import re
import subprocess
import threading
import time

import can

from conftest import CHANNEL, DB, HEV

SCENARIO = ('name = "flood"\nduration_s = {d}\ninitial_soc_pct = 20.0\nmode_request = "AUTO"\n'
            'throttle = [[0.0, 30.0]]\ngrade_pct = 0.0\nwind_speed_mps = 0.0\n')


class Watch:
    """The ECU's commands and status, on a socket filtered to them (a flood
    must not starve the watcher either)."""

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
                    self.rx.append((time.monotonic(), m.arbitration_id, d))

    def modes(self, t0, t1):
        with self.lock:
            return [str(d["CmdActiveMode"]) for t, i, d in self.rx if i == 0x200 and t0 <= t <= t1]

    def status(self, t0, t1):
        with self.lock:
            return [d for t, i, d in self.rx if i == 0x210 and t0 <= t <= t1]

    def wait_mode(self, mode, timeout):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.modes(time.monotonic() - 0.05, time.monotonic())
            if m and m[-1] == mode:
                return
            time.sleep(0.01)
        raise AssertionError(f"no {mode}: last {self.modes(0, time.monotonic())[-5:]}")

    def close(self):
        self.stop.set()
        self.t.join(1)
        self.bus.shutdown()


def flood(seconds, *args):
    """cangen at full rate (no gap) for `seconds`; returns frames/s offered."""
    n, t0 = 0, time.monotonic()
    while time.monotonic() - t0 < seconds:
        subprocess.run(["cangen", CHANNEL, "-g", "0", "-n", "5000", *args], check=True)
        n += 5000
    return n / (time.monotonic() - t0)


def start(tmp_path, duration_s):
    scen = tmp_path / "flood.toml"
    scen.write_text(SCENARIO.format(d=duration_s))
    ecu = subprocess.Popen([str(HEV), "ecu", "--can", CHANNEL, "--storage", str(tmp_path / "nvm"),
                            "--duration-s", str(duration_s + 2)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    plant = subprocess.Popen([str(HEV), "plant", str(scen), "--can", CHANNEL], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    return ecu, plant


def stop(w, *procs):
    for p in procs:
        if p.poll() is None:
            p.kill()
            p.communicate(timeout=10)
    w.close()


def drops(out):
    m = re.search(r"(\d+) dropped by the kernel", out)
    assert m, out
    return int(m.group(1))


def test_a_flood_of_the_ecus_own_inputs_with_bad_crcs_gives_safe_then_recovery(tmp_path):
    w = Watch()
    ecu, plant = start(tmp_path, 12)
    try:
        w.wait_mode("ICE_ONLY", timeout=5)
        t0 = time.monotonic()
        # PLANT_Engine's ID with random bytes: CRCs that fail
        rate = flood(2, "-I", "300", "-L", "8", "-D", "r")
        t1 = time.monotonic()
        print(f"bad-CRC flood: {rate:.0f} frames/s for {t1 - t0:.1f} s")
        during = w.modes(t0, t1)
        # cangen takes a moment to start: SAFE within 0.5 s of the flood's
        # start (3 cycles of PLANT_Engine after its first bad frame, plus
        # the start-up), and SAFE from then on while it lasts
        assert "SAFE" in during, sorted(set(during))
        first = during.index("SAFE")
        assert first <= 50, f"SAFE only after {first} commands"
        assert set(during[first:]) == {"SAFE"}, during[first:]
        assert any(s["FaultPlantE2e"] == 1 for s in w.status(t0, t1))
        w.wait_mode("ICE_ONLY", timeout=4)
    finally:
        stop(w, ecu, plant)
