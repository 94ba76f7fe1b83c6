"""The soak (#32), run by ci/soak inside the VM of ci/vcan-vm, by hand: not
part of ci/test.

1. `hev plant` and `hev ecu` on vcan0 in real time for --minutes (60 by
   default) through UDDS three times end to end, with a tester reading DIDs
   over the kernel's ISO-TP once a second (udsoncan), candump attached as a
   bus monitor, and this process watching every frame. Every minute the
   resident memory of each process is sampled. At the end: the ECU's step
   lateness p50/p99/max and kernel drops (its own report), each frame's
   period and jitter on the bus, the DTCs (none new after the first 30 s),
   the tester's answers. Fails if a process's memory grew by more than 5 %
   (and 2 MiB) from its sample at 5 minutes, a DTC was set, the kernel
   dropped frames, or a tester's request went unanswered.
2. UDDS in lockstep with the ECU's clock started 10 minutes before its
   u32 milliseconds wrap (`hev ecu --clock-start-ms`): the trace and the CSV
   must be the pinned ones (tests/pins.py) byte for byte: nothing happens
   at the wrap."""
import argparse
import collections
import hashlib
import os
import signal
import pathlib
import subprocess
import sys
import threading
import time

import can
from udsoncan.client import Client
from udsoncan.connections import IsoTPSocketConnection

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))
import isotp  # noqa: E402

from hevrig import uds  # noqa: E402
from conftest import rss_kib  # noqa: E402
from pins import T0, UDDS  # noqa: E402

HEV = ROOT / "target" / "release" / "hev"
CHANNEL = "vcan0"


class Periods:
    """Each ID's frame period on the bus (kernel stamps), as a histogram of
    0.1 ms bins: bounded however long it runs."""

    def __init__(self):
        self.last, self.count = {}, collections.Counter()
        self.hist = collections.defaultdict(collections.Counter)
        self.stop = threading.Event()
        self.bus = can.interface.Bus(interface="socketcan", channel=CHANNEL, receive_own_messages=False)
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self):
        while not self.stop.is_set():
            m = self.bus.recv(0.05)
            if m is None or m.is_error_frame:
                continue
            i = m.arbitration_id
            if i in self.last:
                self.hist[i][round((m.timestamp - self.last[i]) * 1e4)] += 1
            self.last[i] = m.timestamp
            self.count[i] += 1

    def summary(self, nominal_ms):
        rows = []
        for i in sorted(self.hist):
            h = self.hist[i]
            n = sum(h.values())
            bins = sorted(h.elements()) if n < 2_000_000 else None
            q = (lambda f: bins[min(len(bins) - 1, int(f * len(bins)))] / 10) if bins else (lambda f: float("nan"))
            nom = nominal_ms.get(i)
            jitter = max(abs(b / 10 - nom) for b in h) if nom else float("nan")
            rows.append((i, n + 1, q(0.5), q(0.99), max(h) / 10, nom, jitter))
        return rows

    def close(self):
        self.stop.set()
        self.t.join()
        self.bus.shutdown()


def nominal_periods_ms():
    import cantools
    db = cantools.database.load_file(str(ROOT / "dbc" / "hev.dbc"))
    return {m.frame_id: m.cycle_time for m in db.messages if m.cycle_time}


class Tester:
    """udsoncan on one kernel ISO-TP socket: DIDs read once a second from a
    thread, and DTCs read between them (one socket for both: two on the
    same addresses would both take the ECU's answers)."""

    def __init__(self):
        addr = isotp.Address(isotp.AddressingMode.Normal_11bits, txid=uds.REQUEST_ID, rxid=uds.RESPONSE_ID)
        conn = IsoTPSocketConnection(CHANNEL, addr)
        # classic CAN frames padded to 8 bytes (ISO 15765-2 9.4.2, as the ECU
        # takes them), blocks of any size
        conn.tpsock.set_fc_opts(bs=0, stmin=0)
        conn.tpsock.set_opts(txpad=0xCC, rxpad=None)
        self.client = Client(conn, config=uds.client_config(request_timeout=2.0))
        self.client.open()
        self.lock, self.stop = threading.Lock(), threading.Event()
        self.answered, self.errors = 0, []
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self):
        while not self.stop.wait(1.0):
            try:
                with self.lock:
                    self.client.read_data_by_identifier([uds.did("Soc"), uds.did("ActiveMode")])
                self.answered += 1
            except Exception as e:  # noqa: BLE001
                self.errors.append(f"{time.strftime('%H:%M:%S')} {type(e).__name__}: {e}")

    def dtcs(self):
        """The confirmed DTCs."""
        with self.lock:
            return sorted(hex(d.id) for d in self.client.get_dtc_by_status_mask(0x08).service_data.dtcs)

    def close(self):
        self.stop.set()
        self.t.join()
        self.client.close()


def soak(minutes, work):
    rt = ["--rt-priority", "20"] if os.geteuid() == 0 else []
    cycle = work / "udds3.csv"
    rows = [line for line in (ROOT / "sim" / "cycles" / "udds.csv").read_text().splitlines()[1:] if line]
    with open(cycle, "w") as f:
        f.write("time_s,speed_mps\n")
        for k in range(3):
            for r in rows[(1 if k else 0):]:
                t, v = r.split(",")
                f.write(f"{float(t) + 1369 * k:g},{v}\n")
    plant = subprocess.Popen([str(HEV), "plant", str(cycle), "--can", CHANNEL, *rt], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    time.sleep(1.0)  # the plant's frames on the bus before the ECU looks for them
    ecu = subprocess.Popen([str(HEV), "ecu", "--can", CHANNEL, "--storage", str(work / "nvm"),
                            "--duration-s", str(minutes * 60 + 300), *rt], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    for line in ecu.stderr:
        if line.startswith("hev ecu: ready"):
            break
    ecu_start = time.time()
    ecu_err = []
    threading.Thread(target=lambda: ecu_err.extend(ecu.stderr), daemon=True).start()
    monitor = subprocess.Popen(["candump", CHANNEL], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    periods = Periods()
    tester = Tester()
    time.sleep(30)
    dtcs_at_30s = tester.dtcs()
    procs = {"hev ecu": ecu.pid, "hev plant": plant.pid, "candump": monitor.pid, "soak.py (monitor, tester)": os.getpid()}
    samples = {name: [] for name in procs}
    end = ecu_start + minutes * 60
    while ecu.poll() is None:
        for name, pid in procs.items():
            samples[name].append(rss_kib(pid))
        if time.time() + 60 > end:
            break
        time.sleep(60)
    time.sleep(max(0.0, end - time.time()))
    dtcs_at_end = tester.dtcs()
    tester.close()
    answers, errors = [tester.answered], tester.errors
    ecu.send_signal(signal.SIGINT)  # it stops, and reports
    out = ecu.communicate(timeout=120)[0]
    periods.close()
    monitor.terminate()
    plant.terminate()
    plant.communicate(timeout=30)
    failed = []
    print(f"soak: {minutes} min of UDDS (three end to end) in real time on {CHANNEL}")
    print(out.strip())
    print("resident memory, KiB, one sample a minute:")
    for name, s in samples.items():
        s = [x for x in s if x is not None]
        print(f"  {name:28s} " + " ".join(str(x) for x in s))
        if len(s) > 6:
            base, last = s[5], s[-1]
            if last - base > max(0.05 * base, 2048):
                failed.append(f"{name}: memory grew from {base} KiB (5 min) to {last} KiB")
    nominal = nominal_periods_ms()
    print("frame periods on the bus, ms: id, frames, p50, p99, max, nominal, worst |period - nominal|")
    for i, n, p50, p99, mx, nom, jit in periods.summary(nominal):
        print(f"  0x{i:03X} {n:8d} {p50:7.1f} {p99:7.1f} {mx:7.1f} {nom if nom else '-':>7} {jit:7.1f}")
    print(f"tester: {answers[0]} requests answered, {len(errors)} not")
    for e in errors[:10]:
        print("  ", e)
    print(f"confirmed DTCs at 30 s: {dtcs_at_30s}; at the end: {dtcs_at_end}")
    if set(dtcs_at_end) - set(dtcs_at_30s):
        failed.append(f"new DTCs: {sorted(set(dtcs_at_end) - set(dtcs_at_30s))}")
    if errors:
        failed.append(f"{len(errors)} tester requests unanswered")
    if " 0 dropped by the kernel" not in out:
        failed.append("the kernel dropped frames")
    if ecu.returncode != 0:
        failed.append(f"hev ecu exited {ecu.returncode}: {''.join(ecu_err)[-2000:]}")
    return failed


def lockstep_across_the_wrap(work):
    start = (1 << 32) - 600_000
    ecu = subprocess.Popen([str(HEV), "ecu", "--can", CHANNEL, "--storage", str(work / "nvm-wrap"), "--lockstep",
                            "--clock-start-ms", str(start)], stderr=subprocess.PIPE, text=True)
    for line in ecu.stderr:
        if line.startswith("hev ecu: ready"):
            break
    threading.Thread(target=lambda: list(ecu.stderr), daemon=True).start()
    log, csv = work / "wrap.log", work / "wrap.csv"
    r = subprocess.run([str(HEV), "plant", "udds", "--can", CHANNEL, "--lockstep", "--t0", str(T0), "--log",
                        str(log), "--csv", str(csv)], capture_output=True, text=True, timeout=3000)
    ecu.terminate()
    ecu.wait(30)
    digest = lambda p: hashlib.sha256(p.read_bytes()).hexdigest()  # noqa: E731
    print(f"UDDS in lockstep, the ECU's clock from {start} ms (its wrap at 600 s): {r.stdout.strip()}")
    print(f"  trace {digest(log)} (pinned {UDDS['lockstep_log']}), CSV {digest(csv)} (pinned {UDDS['csv']})")
    if r.returncode != 0 or digest(log) != UDDS["lockstep_log"] or digest(csv) != UDDS["csv"]:
        return ["the lockstep UDDS across the clock's wrap is not the pinned run"]
    return []


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=int, default=60)
    ap.add_argument("--skip-soak", action="store_true")
    a = ap.parse_args()
    work = pathlib.Path("/tmp/soak")
    work.mkdir(exist_ok=True)
    failed = [] if a.skip_soak else soak(a.minutes, work)
    failed += lockstep_across_the_wrap(work)
    for f in failed:
        print("soak: FAILED:", f)
    print("soak: passed" if not failed else "soak: failed")
    sys.exit(1 if failed else 0)


if __name__ == "__main__":
    main()
