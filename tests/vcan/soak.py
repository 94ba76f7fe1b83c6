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
import re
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
# The ECU's step budget in the emulator (StepBudget, written by the tester;
# the calibration's 1,000 us holds on a host and on the image)
EMULATOR_STEP_BUDGET_US = 5000
CHANNEL = "vcan0"


# The 10 ms frames whose gaps show the emulated machine stalling: the ECU's
# actuator command and the plant's engine frame (two processes).
STALL_IDS = (0x200, 0x300)
STALL_GAP_S = 0.015
# What a DTC needs to be laid to a stall: an input timeout (U0xxx), a gap of
# 30 ms in either; a step over its budget (P0606), its own frame 0x200 a
# period plus the budget late. A vCPU the host preempted and a step that
# really ran long look the same from inside the guest: the second is
# reported here, not proven absent (ci/perf times the step on the host).
DTC_NEEDS = {"P0606-00": ((0x200,), 0.010 + EMULATOR_STEP_BUDGET_US / 1e6)}
DEFAULT_NEEDS = (STALL_IDS, 0.030)


class Periods:
    """Each ID's frame period on the bus (kernel stamps), as a histogram of
    0.1 ms bins: bounded however long it runs. The gaps of the 10 ms frames
    of STALL_IDS over STALL_GAP_S are kept (the last 500,000), to lay the
    DTCs beside."""

    def __init__(self):
        # an hour under TCG had over 10,000 gaps of 15 ms, which a deque
        # of 10,000 lost before the DTCs were laid beside them: 500,000
        # (24 MB at most) holds a day's
        self.gaps = collections.deque(maxlen=500_000)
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
                if i in STALL_IDS and m.timestamp - self.last[i] > STALL_GAP_S:
                    self.gaps.append((self.last[i], m.timestamp, i))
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


DTC_EVENT = re.compile(r"hev ecu: DTC (\S+) (\w+) set \(occurrence \d+\) at ([\d.]+)")


def unexplained_dtcs(ecu_stderr, since, gaps):
    """The DTCs set after `since` (epoch s) that no stall of the bus
    explains: none of STALL_IDS's gaps began before it and ended less than
    a second before it (the ECU notes a timeout as the gap passes its
    limit, or as the machine resumes). With each, whether one did."""
    events = []
    for line in ecu_stderr:
        m = DTC_EVENT.search(line)
        if m and float(m.group(3)) > since:
            t = float(m.group(3))
            ids, least_s = DTC_NEEDS.get(m.group(1), DEFAULT_NEEDS)
            gap = next(((a, b, i) for a, b, i in gaps if i in ids and b - a >= least_s and a <= t <= b + 1.0), None)
            events.append((m.group(1), m.group(2), t, gap))
    return events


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

    def allow_for_the_emulator(self, budget_us):
        """Writes the step budget (StepBudget, a calibration DID: extended
        session, unlocked) as a calibration engineer would for a slower
        target: under TCG a step's wall time includes translating code run
        for the first time and the host preempting a vCPU (1.5-2 ms, where
        the step takes microseconds on this machine's host)."""
        with self.lock:
            self.client.change_session(3)
            seed = self.client.request_seed(1).service_data.seed
            self.client.send_key(2, uds.bench_key(seed))
            self.client.write_data_by_identifier(uds.did("StepBudget"), budget_us)
            self.client.change_session(1)

    def clear_dtcs(self):
        with self.lock:
            self.client.clear_dtc(0xFFFFFF)

    def dtcs(self):
        """The confirmed DTCs."""
        with self.lock:
            return sorted(hex(d.id) for d in self.client.get_dtc_by_status_mask(0x08).service_data.dtcs)

    def close(self):
        self.stop.set()
        self.t.join()
        self.client.close()


class ConsoleMonitor:
    """`hev console --listen-only` in a tmux pane (160x50), switched to its
    bus monitor (key `b`), as a person watching the bus would leave it."""

    def __init__(self):
        self.session = f"soak-{os.getpid()}"
        subprocess.run(["tmux", "new-session", "-d", "-s", self.session, "-x", "160", "-y", "50",
                        f"exec {HEV} console --can {CHANNEL} --listen-only"], check=True)
        self.pid = int(self._tmux("display", "-p", "-t", self.session, "#{pane_pid}").strip())
        time.sleep(1.0)
        self._tmux("send-keys", "-t", self.session, "b")

    def _tmux(self, *args):
        return subprocess.run(["tmux", *args], capture_output=True, text=True, check=True).stdout

    def screen(self):
        return self._tmux("capture-pane", "-t", self.session, "-p")

    def close(self):
        """Quits it with `q`."""
        self._tmux("send-keys", "-t", self.session, "q")
        for _ in range(50):
            if rss_kib(self.pid) is None:
                break
            time.sleep(0.1)
        subprocess.run(["tmux", "kill-server"], capture_output=True)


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
    console = ConsoleMonitor()
    periods = Periods()
    tester = Tester()
    tester.allow_for_the_emulator(EMULATOR_STEP_BUDGET_US)
    time.sleep(30)
    dtcs_at_30s = tester.dtcs()
    # the start (the first steps, the tester's unlock) is left behind: from
    # here on no DTC may be set that a stall of the emulator does not explain
    tester.clear_dtcs()
    cleared_at = time.time()
    procs = {"hev ecu": ecu.pid, "hev plant": plant.pid, "candump": monitor.pid, "hev console": console.pid, "soak.py (monitor, tester)": os.getpid()}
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
    screen = console.screen()  # while the ECU still runs
    tester.close()
    answers, errors = [tester.answered], tester.errors
    ecu.send_signal(signal.SIGINT)  # it stops, and reports
    out = ecu.communicate(timeout=120)[0]
    periods.close()
    console.close()
    monitor.terminate()
    plant.terminate()
    plant.communicate(timeout=30)
    failed = []
    print(f"soak: {minutes} min of UDDS (three end to end) in real time on {CHANNEL}")
    print(out.strip())
    print("hev ecu's stderr (its last 20 lines):")
    for line in ecu_err[-20:]:
        print("  " + line.rstrip())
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
    print("the console's bus monitor at the end:")
    print("\n".join("  " + line for line in screen.splitlines() if line.strip()))
    stale = next((line for line in screen.splitlines() if "Timed out" in line), "")
    if "ActuatorCommand" not in screen or "ActuatorCommand" in stale:
        failed.append("the console's bus monitor did not show the ECU's frames fresh at the end")
    print(f"tester: {answers[0]} requests answered, {len(errors)} not")
    for e in errors[:10]:
        print("  ", e)
    print(f"confirmed DTCs at 30 s: {dtcs_at_30s} (then cleared); at the end: {dtcs_at_end}")
    gaps = list(periods.gaps)
    longest = sorted(gaps, key=lambda g: g[0] - g[1])[:5]
    print(f"stalls: {len(gaps)} gaps over {STALL_GAP_S * 1000:.0f} ms in 0x200/0x300, "
          f"{sum(1 for a, b, _ in gaps if b - a > 0.03)} over 30 ms, "
          f"{sum(1 for a, b, _ in gaps if b - a > 0.1)} over 100 ms; longest: "
          + ", ".join(f"0x{i:03X} {1000 * (b - a):.0f} ms at {a:.3f}" for a, b, i in longest))
    events = unexplained_dtcs(ecu_err, cleared_at, gaps)
    for code, name, t, gap in events:
        why = f"in the {1000 * (gap[1] - gap[0]):.0f} ms gap of 0x{gap[2]:03X} from {gap[0]:.3f}" if gap else "NO STALL"
        print(f"  DTC {code} {name} at {t:.3f}: {why}")
    if any(gap is None for *_, gap in events):
        failed.append("DTCs set that no stall of the bus explains: "
                      + ", ".join(f"{c} at {t:.3f}" for c, _, t, g in events if g is None))
    if dtcs_at_end and not events:
        failed.append(f"DTCs at the end {dtcs_at_end} that the ECU did not report setting")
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
