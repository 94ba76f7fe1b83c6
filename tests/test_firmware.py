"""The firmware image itself in the loop (#14): the Cortex-M4 build
(firmware/, thumbv7em-none-eabihf) on QEMU's emulated Arm MPS2 AN386, its
CAN controller an SLCAN link over the emulated UART0, on a TCP socket.
python-can's own `slcan` interface is the adapter on the host side; the
python restbus plays the plant and the driver through it, with E2E.

The restbus tests here run in lockstep (the image booted with its
`lockstep` argument, each tick's PLANT_Sync answered by ECU_SyncAck): in
real time a python sender on a loaded two-core machine, beside a TCG
emulator moving the one-byte UART, missed the image's 30 ms timeouts and
the image was rightly in SAFE (CI, 2026-12-17). What the image does in real
time on its SysTick is checked with the plant in Rust:
`test_hev_fil_runs_the_image_in_real_time_...`."""
import hashlib
import os
import pathlib
import re
import shutil
import socket
import struct
import subprocess
import sys
import threading
import time

import can
import pytest

sys.path.insert(0, os.path.dirname(__file__))
from pins import PAPER, T0  # noqa: E402
from restbus import DB, Restbus, check_plant_timeout, mode  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parent.parent
FW = ROOT / "firmware" / "target" / "thumbv7em-none-eabihf" / "release" / "hev-ecu-firmware"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Image:
    """qemu-system-arm running the image; its semihosting output in `lines`."""

    def __init__(self, tmp=None, lockstep=False, icount=False):
        if shutil.which("qemu-system-arm") is None:
            pytest.fail("qemu-system-arm is missing: ci/setup installs it (apt qemu-system-arm)")
        if not FW.exists():
            Image.build()
        self.port = free_port()
        # QEMU's monitor on a socket, where a test resets the chip
        self.monitor_path = str(tmp / "monitor.sock") if tmp else None
        self.proc = subprocess.Popen(
            ["qemu-system-arm", "-M", "mps2-an386", "-nographic",
             "-monitor", f"unix:{self.monitor_path},server=on,wait=off" if self.monitor_path else "none",
             # the image's command line: `lockstep` steps it on PLANT_Sync from boot
             "-semihosting-config", "enable=on,target=native,arg=hev-ecu-firmware" + (",arg=lockstep" if lockstep else ""),
             "-kernel", str(FW),
             # its cycle counts instruction counts (as `hev fil --icount`)
             *(["-icount", "shift=0,align=off,sleep=off"] if icount else []),
             "-serial", f"tcp:127.0.0.1:{self.port},server=on,wait=on,nodelay=on"],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.lines = []
        threading.Thread(target=self._read, daemon=True).start()

    @staticmethod
    def build():
        r = subprocess.run(["cargo", "build", "--release"], cwd=ROOT / "firmware", capture_output=True, text=True)
        assert r.returncode == 0, f"the firmware did not build (thumbv7em-none-eabihf: ci/setup):\n{r.stderr}"

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def connect(self):
        """python-can's slcan interface on the image's UART (QEMU waits for it)."""
        end = time.monotonic() + 20
        while True:
            try:
                bus = can.Bus(interface="slcan", channel=f"socket://127.0.0.1:{self.port}", sleep_after_open=0)
                # a short send queue: on a loaded machine the one-byte UART
                # can take less than the restbus offers, and a deep TCP
                # buffer would hold seconds of stale frames ahead of new
                # values (the sender blocks instead, and skips the cycles
                # it missed)
                sock = bus.serialPortOrig._socket
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
                # a line goes out when written, as on a serial line: with
                # Nagle's algorithm a tick's small writes wait for QEMU's
                # delayed ACK (40 ms), four ticks' worth of time
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                return bus
            except can.CanInitializationError:
                assert self.proc.poll() is None, "\n".join(self.lines)
                assert time.monotonic() < end, "the emulated UART never listened"
                time.sleep(0.05)

    def raw(self):
        """A plain TCP connection to the UART, once QEMU listens."""
        end = time.monotonic() + 20
        while True:
            try:
                return socket.create_connection(("127.0.0.1", self.port), timeout=5)
            except ConnectionRefusedError:
                assert self.proc.poll() is None, "\n".join(self.lines)
                assert time.monotonic() < end, "the emulated UART never listened"
                time.sleep(0.05)

    def wait_line(self, pattern, timeout=20.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for line in list(self.lines):
                m = re.search(pattern, line)
                if m:
                    return m
            assert self.proc.poll() is None, "the image stopped:\n" + "\n".join(self.lines)
            time.sleep(0.05)
        raise AssertionError(f"no line matching {pattern!r}; the image printed:\n" + "\n".join(self.lines))

    def monitor(self, command):
        """A command to QEMU's monitor (e.g. system_reset: the chip's reset)."""
        with socket.socket(socket.AF_UNIX) as s:
            s.settimeout(10)
            s.connect(self.monitor_path)
            got = b""
            while not got.endswith(b"(qemu) "):  # its banner, then the prompt
                got += s.recv(4096)
            s.sendall(command.encode() + b"\n")
            got = b""
            while b"(qemu) " not in got:  # the command echoed, done, the next prompt
                got += s.recv(4096)

    def stop(self):
        self.proc.kill()
        self.proc.wait(5)


@pytest.fixture
def image(tmp_path):
    im = Image(tmp_path, lockstep=True)
    yield im
    im.stop()


@pytest.fixture
def restbus(image):
    bus = image.connect()
    r = Restbus(bus, lockstep=True)
    yield r
    r.close()
    bus.shutdown()
    assert r.error is None, r.error
    # every tick answered, unless the test took the link down on purpose
    assert r.unanswered == 0 or r.tolerate_unanswered, r.account()
    print(r.account(), r.ack_stats())


def test_the_image_boots_and_answers_as_an_slcan_adapter(image):
    with image.raw() as s:
        s.sendall(b"V\rN\rS6\rF\rX\r")
        got = b""
        end = time.monotonic() + 10
        while got.count(b"\r") + got.count(b"\x07") < 5 and time.monotonic() < end:
            got += s.recv(100)
    assert got == b"V0101\rNHEV1\r\rF00\r\x07", got
    image.wait_line(r"hev-ecu-firmware: mps2-an386, SLCAN on UART0")


def test_a_bus_fault_takes_the_images_link_bus_off_and_128_frames_recover_it(tmp_path):
    """ISO 11898-1:2015 12.1.4 on the image's SLCAN link, which keeps the
    fault confinement a CAN controller would (hev_ecu::bus_state): the
    rig's `!1` makes every transmission fail; the ECU's next frame is
    retried, +8 each attempt, to bus-off (TEC 256); nothing is sent then,
    and `F` reports Lawicel's flags EI, EPI and BEI with the rig's bus-off
    bit (0x10). With the fault ended (`!0`), 127 frames going by leave it
    off; the 128th recovers it, and the ECU's frames come back."""
    im = Image(tmp_path)  # real time: the image steps on its SysTick
    try:
        with im.raw() as s:
            s.settimeout(20)
            got = bytearray()

            def lines_until(pred, timeout=20.0):
                end = time.monotonic() + timeout
                while not pred(got):
                    assert time.monotonic() < end, bytes(got[-400:])
                    got.extend(s.recv(4096))
                return bytes(got)

            # an `F` answer: at the start or after another line's \r
            ANSWER = rb"(?<![^\r])F([0-9A-F]{2})\r"

            def status(k):
                """The k-th `F` answer (0-based)."""
                answers = re.findall(ANSWER, lines_until(lambda g: len(re.findall(ANSWER, bytes(g))) > k))
                return int(answers[k], 16)

            s.sendall(b"O\rF\r")
            assert status(0) == 0x00
            # the ECU steps every 10 ms: its frames on the link
            lines_until(lambda g: g.count(b"\rt200") >= 3)
            s.sendall(b"!1\r")
            im.wait_line(r"controller bus-off tec 256 bus-offs 1")
            s.sendall(b"F\rF\r")
            assert status(1) == 0xB4, hex(status(1))  # EI | bus-off | EPI | BEI
            assert status(2) == 0x34, hex(status(2))  # BEI read: no attempt since
            # off the bus: not one frame over the next 20 of its steps (a
            # junk line makes it print its status line, with its steps)
            m = im.wait_line(r"(\d+) steps, .*slcan (\d+) lines discarded.*controller bus-off tec 256")
            off_step, discards = int(m.group(1)), int(m.group(2))
            quiet_from = len(got)
            step = off_step
            while step < off_step + 20:
                discards += 1
                s.sendall(b"junk\r")
                step = int(im.wait_line(rf"(\d+) steps, .*slcan {discards} lines discarded").group(1))
            lines_until(lambda g: bytes(g).count(b"\x07") >= discards)
            assert b"\rt" not in bytes(got[quiet_from:]), bytes(got[quiet_from:])
            s.sendall(b"!0\r" + b"t1230\r" * 127 + b"F\r")
            assert status(3) == 0x34, hex(status(3))  # still off after 127
            s.sendall(b"t1230\r")
            im.wait_line(r"controller error-active tec \d+ bus-offs 1")
            n = len(got)
            lines_until(lambda g: bytes(g[n:]).count(b"\rt200") >= 3)
            s.sendall(b"F\r")
            assert status(4) == 0x00, hex(status(4))
    finally:
        im.stop()
    print("\n".join(im.lines))


def test_the_image_runs_table_1_on_the_bus(restbus):
    """Timeouts in simulated seconds (lockstep): about three times what the
    image takes (0.36, 0.60 and 0.35 s, its start-up debounce, the minimum
    dwell and the band ramps)."""
    r = restbus
    r.values.update(ThrottlePedal=5.0, VehicleSpeed=0.0, BatterySoc=50.0)
    d = r.wait_for(lambda d: mode(d) == "CHARGING" and d["RingBandForceCmd"] == 3000, timeout=1.0)
    assert d["SunBandForceCmd"] == 0 and str(d["MgSwitchCmd"]) == "FORWARD"
    r.values.update(ThrottlePedal=30.0, BatterySoc=20.0)
    d = r.wait_for(lambda d: mode(d) == "ICE_ONLY" and d["SunBandForceCmd"] == 2000, timeout=1.5)
    assert d["RingBandForceCmd"] == 0 and str(d["MgSwitchCmd"]) == "GROUNDED"
    r.values.update(BatterySoc=65.0, VehicleSpeed=80.0)
    d = r.wait_for(lambda d: mode(d) == "SYNERGY" and d["SunBandForceCmd"] == 0, timeout=1.0)
    assert str(d["MgSwitchCmd"]) == "REVERSE"
    with r.lock:
        frames = list(r.rx)
    for _, n, x in frames:
        if n == "ECU_ActuatorCommand":
            assert not (x["SunBandForceCmd"] > 64 and x["RingBandForceCmd"] > 64), x


def test_garbage_and_truncated_lines_are_discarded_and_counted(image, restbus):
    r = restbus
    r.values.update(ThrottlePedal=5.0, BatterySoc=50.0)
    r.wait_for(lambda d: mode(d) == "CHARGING", timeout=1.0)
    # garbage, a frame line cut short, one too long, an ID over 11 bits
    for junk in [b"\x00\xffgarbage\r", b"t2003DE\r", b"t1008" + b"00" * 12 + b"\r", b"t8001AA\r"]:
        r.write_raw(junk)
    # the image prints its count each time it changes: 1, 2, 3, then 4
    image.wait_line(r"slcan 4 lines discarded")
    # the link and the ECU go on: still charging, the next frames accepted
    r.wait_for(lambda d: mode(d) == "CHARGING", timeout=0.1)
    n = r.rx_count
    r.wait_for(lambda d: r.rx_count > n + 20, timeout=0.5)
    print("\n".join(image.lines))  # the status lines: lateness, stack high-water mark


def test_a_plant_that_falls_silent_gives_the_safe_state(restbus):
    check_plant_timeout(restbus)


def static_ram_b(elf):
    """RAM the image holds from boot: .data, .bss and .uninit (the records)."""
    out = subprocess.run(["readelf", "-S", "-W", str(elf)], capture_output=True, text=True, check=True).stdout
    size = {}
    for line in out.splitlines():
        f = line.split("]", 1)[-1].split()
        if len(f) > 5 and f[0].startswith("."):
            size[f[0]] = int(f[4], 16)
    return sum(size.get(s, 0) for s in (".data", ".bss", ".uninit"))


def sha256(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


TICKS = {"engine-drive": 4000, "recharge": 2000, "synergy": 4000}


@pytest.mark.parametrize("name", sorted(PAPER))
def test_hev_fil_runs_the_paper_run_with_the_image_in_lockstep_byte_for_byte(hev, name, tmp_path):
    """One command (`hev fil`) starts the emulated chip, links the plant to
    its UART and runs the scenario in lockstep: the trace and the CSV are
    the pinned ones of the host ECU on vcan0 (tests/pins.py), byte for byte."""
    if not FW.exists():
        Image.build()
    log, csv = tmp_path / f"{name}.log", tmp_path / f"{name}.csv"
    r = subprocess.run([hev, "fil", name, "--image", str(FW), "--log", str(log), "--csv", str(csv), "--t0", str(T0)],
                       capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr + r.stdout
    assert " 0 ticks unanswered" in r.stdout, r.stdout
    assert sha256(csv) == PAPER[name]["csv"], "the image's run differs from the host ECU's"
    assert sha256(log) == PAPER[name]["lockstep_log"], "the image's frames differ from the host ECU's"
    # the image's own account: every tick stepped, none over its budget, no line lost
    status = [s for s in r.stdout.splitlines() if re.match(r"image: hev-ecu-firmware: \d+ steps", s)]
    assert status, r.stdout
    last = status[-1]
    assert f": {TICKS[name]} steps" in last, last
    assert " 0 deadline misses" in last and " 0 lines discarded" in last and " 0 frames not sent" in last, last


def test_hev_fil_names_the_part_that_failed(hev, tmp_path):
    r = subprocess.run([hev, "fil", "recharge", "--image", str(tmp_path / "nosuch.elf")], capture_output=True, text=True)
    assert r.returncode == 1 and "no firmware image at" in r.stderr and "nosuch.elf" in r.stderr, r.stderr
    if not FW.exists():
        Image.build()
    r = subprocess.run([hev, "fil", "recharge", "--image", str(FW), "--qemu", str(tmp_path / "no-qemu")],
                       capture_output=True, text=True)
    assert r.returncode == 1 and "no-qemu cannot be started" in r.stderr, r.stderr
    bad = tmp_path / "not-an-image.elf"
    bad.write_bytes(b"\x7fELF but not one")
    r = subprocess.run([hev, "fil", "recharge", "--image", str(bad)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "the emulator exited" in r.stderr, r.stderr


def test_hev_fil_counts_the_images_instructions_per_step(hev):
    """QEMU's -icount makes the image's cycle counts instruction counts."""
    if not FW.exists():
        Image.build()
    r = subprocess.run([hev, "fil", "recharge", "--image", str(FW), "--icount"], capture_output=True, text=True,
                       timeout=1800)
    assert r.returncode == 0, r.stderr + r.stdout
    m = re.search(r"instructions per 10 ms step .*: mean (\d+), max (\d+)", r.stdout)
    assert m, r.stdout
    mean, worst = int(m.group(1)), int(m.group(2))
    print(f"the image's step: {mean} instructions on average, {worst} at most")
    # an ECU step is thousands of instructions: zero or millions would be a broken count
    assert 1_000 < mean <= worst < 1_000_000, (mean, worst)


def test_a_reset_of_the_chip_keeps_its_fault_memory_and_it_rejoins_the_bus(image, restbus):
    """The DTC stored before a reset (QEMU's system_reset: the core and its
    peripherals restart, RAM stays) is read back from the records at boot;
    the image opens its SLCAN channel again and runs on."""
    r = restbus
    r.values.update(ThrottlePedal=5.0, BatterySoc=50.0)
    r.wait_for(lambda d: mode(d) == "CHARGING", timeout=1.0)
    r.plant_on = False
    r.wait_for(lambda s: s["FaultPlantTimeout"] == 1, name="ECU_Status", timeout=0.2)
    r.plant_on = True
    st = r.wait_for(lambda s: s["FaultPlantTimeout"] == 0 and s["DtcCount"] >= 1, name="ECU_Status", timeout=1.0)
    dtcs = st["DtcCount"]
    boots = sum("SLCAN on UART0" in s for s in image.lines)
    image.monitor("system_reset")
    # the second boot line, with what it kept
    m = None
    end = time.monotonic() + 20
    while m is None and time.monotonic() < end:
        lines = [s for s in image.lines if "SLCAN on UART0" in s]
        if len(lines) > boots:
            m = re.search(r"(\d+) DTC\(s\) kept", lines[-1])
        time.sleep(0.05)
    assert m, "no second boot:\n" + "\n".join(image.lines)
    assert int(m.group(1)) == dtcs, (m.group(0), dtcs)
    # an adapter starts closed after a reset: the host opens it again. Until
    # then the image hears no PLANT_Sync and the restbus's ticks go
    # unanswered; its first step comes at a tick far from its clock's zero,
    # with inputs stamped at zero, which may add DTCs (a timeout): the kept
    # ones stay, the mode comes back.
    r.tolerate_unanswered = True
    r.write_raw(b"O\r")
    n = r.rx_count
    r.wait_for(lambda d: r.rx_count > n and mode(d) == "CHARGING", timeout=1.0)
    r.wait_for(lambda s: s["DtcCount"] >= dtcs, name="ECU_Status", timeout=0.5)
    # the RAM budget (ci/size: 16 KiB with the stack, since #29), over what this test made the
    # image do: boot on stored records, DTCs set and stored, a reset. A
    # discarded line makes it print its status (the high-water mark since
    # the second boot); the first run's lines came with its DTCs.
    r.write_raw(b"junk\r")
    image.wait_line(r"slcan 1 lines discarded")
    stacks = [int(m.group(1)) for m in (re.search(r"stack (\d+) B", s) for s in image.lines) if m]
    assert len(stacks) >= 2, "\n".join(image.lines)
    ram = static_ram_b(FW)
    print(f"RAM: {ram} B static (the records' slots included) + {max(stacks)} B stack = {ram + max(stacks)} B")
    assert ram + max(stacks) <= 16384, f"{ram} B static + {max(stacks)} B of stack is over 16 KiB"


def killable_qemu(tmp_path):
    """An emulator that writes its PID where a test finds it, to kill it."""
    pidfile = tmp_path / "qemu.pid"
    wrapper = tmp_path / "qemu"
    wrapper.write_text(f"#!/bin/sh\necho $$ > {pidfile}\nexec qemu-system-arm \"$@\"\n")
    wrapper.chmod(0o755)
    return wrapper, pidfile


def test_hev_fil_stops_and_says_so_when_the_emulated_chip_dies_mid_run(hev, tmp_path):
    """The emulator killed mid-run: `hev fil` ends at once (not a tick
    timeout per remaining tick), exit 1, naming the emulator's end."""
    if not FW.exists():
        Image.build()
    wrapper, pidfile = killable_qemu(tmp_path)
    log = tmp_path / "run.log"
    p = subprocess.Popen([hev, "fil", "synergy", "--image", str(FW), "--qemu", str(wrapper), "--log", str(log)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # under way: the trace has grown past its first buffers
    end = time.monotonic() + 120
    while not (log.exists() and log.stat().st_size > 64_000):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < end, "the run never got under way"
        time.sleep(0.05)
    os.kill(int(pidfile.read_text()), 9)
    t = time.monotonic()
    out, err = p.communicate(timeout=60)
    assert p.returncode == 1, out + err
    assert "the emulator exited (signal: 9" in err, err
    assert time.monotonic() - t < 10, "it waited for the dead chip"


def test_hev_fil_runs_the_image_in_real_time_and_a_lost_link_leaves_the_plant_in_its_safe_defaults(hev, tmp_path):
    """`hev fil --realtime`: the plant on the wall clock, the image on its
    own SysTick, each reporting its lateness. The emulator is killed mid-run
    (the link to the image gone, as a killed bridge takes it): the plant
    runs on alone and its command timeout puts the safe defaults in force
    within 100 ms; the run ends at its end, exit 1 naming the emulator's end."""
    if not FW.exists():
        Image.build()
    wrapper, pidfile = killable_qemu(tmp_path)
    log, csv = tmp_path / "run.log", tmp_path / "run.csv"
    p = subprocess.Popen([hev, "fil", "recharge", "--realtime", "--image", str(FW), "--qemu", str(wrapper),
                          "--log", str(log), "--csv", str(csv)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    # charging, as the image commands it: its ECU_ActuatorCommand frames
    # (0x200) arrive; then the chip dies, after its status line of the
    # 1000th step (11 s of commands: the lateness below is that line's)
    end = time.monotonic() + 90
    while not (log.exists() and log.read_text().count(" 200#") > 1100):
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < end, "the image never commanded the plant"
        time.sleep(0.05)
    os.kill(int(pidfile.read_text()), 9)
    out, err = p.communicate(timeout=120)
    assert p.returncode == 1 and "the image's link was lost mid-run" in err and "signal: 9" in err, out + err
    m = re.search(r"real time on the image's SLCAN link: .* tick lateness p50 (\d+) us p99 (\d+) us max (\d+) us, "
                  r"(\d+) deadline misses", out)
    assert m, out
    print(m.group(0))
    m = re.search(r"link lost at (\d+) ms \((.*)\); the ECU's last command at (\d+) ms; "
                  r"the plant's safe defaults from (\d+) ms, (\d+) ms after the ECU's last command", out)
    assert m, out
    lost_ms, last_ms, safe_ms = int(m.group(1)), int(m.group(3)), int(m.group(4))
    print(m.group(0))
    # the command timeout (100 ms, strictly exceeded: the step after it)
    assert safe_ms - last_ms <= 101 and safe_ms - lost_ms <= 100, (last_ms, lost_ms, safe_ms)
    assert 1_000 < last_ms < 19_000, last_ms
    # the run went on to its end without the ECU: 20 s of samples, the
    # engine left at idle with the bands released from the safe defaults on
    rows = csv.read_text().splitlines()
    head = rows[0].split(",")
    last = dict(zip(head, rows[-1].split(",")))
    assert float(last["time_s"]) == 20.0, last["time_s"]
    # the image's own account while it ran: its steps' lateness, none over 10 ms
    status = [s for s in out.splitlines() if re.match(r"image: hev-ecu-firmware: \d+ steps", s)]
    # (the cold first step apart: under TCG the emulator translates the
    # step's code as it first runs it, on the wall clock; -icount counts
    # that step's instructions as any other's)
    assert status and " 0 over 10 ms" in status[-1], status
    assert int(re.match(r"image: hev-ecu-firmware: (\d+) steps", status[-1]).group(1)) >= 1000, status
    print(status[-1])


def test_hev_fil_with_a_bus_fault_on_the_images_link_the_plant_takes_its_safe_defaults_and_the_rig_recovers(hev, tmp_path):
    """`hev fil --realtime --bus-fault 4..4.5`: the real plant against the
    image, whose link fails every transmission for half a second (the
    rig's `!1`, `!0`). The image's link goes bus-off (TEC 256), it sends
    nothing, and the plant's command timeout puts its safe defaults in
    force 100 ms after the ECU's last command (strictly exceeded: the step
    after it); the fault ended, 128 of the plant's frames recover the link,
    the ECU commands again, and Charging comes back. Where in the run this
    comes depends on how far the emulated chip lags the plant on a loaded
    machine: the test asks what happened, not when."""
    if not FW.exists():
        Image.build()
    log, csv = tmp_path / "run.log", tmp_path / "run.csv"
    r = subprocess.run([hev, "fil", "recharge", "--realtime", "--bus-fault", "4..4.5", "--image", str(FW),
                        "--log", str(log), "--csv", str(csv)], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    out = r.stdout
    status = [s for s in out.splitlines() if s.startswith("image: hev-ecu-firmware: ")]
    off = [k for k, s in enumerate(status) if "controller bus-off tec 256" in s]
    back = [k for k, s in enumerate(status) if "controller error-active tec" in s and "bus-offs 0" not in s]
    assert off and back and back[-1] > off[0], "\n".join(status)
    silences = [tuple(int(x) if x != "never" else None for x in m.groups()) for m in re.finditer(
        r"the ECU fell silent: its last command at (\d+) ms; the plant's safe defaults from (\d+) ms, "
        r"\d+ ms after it; its commands back at (\d+|never)(?: ms)?", out)]
    print("\n".join(status[-3:]), silences, sep="\n")
    # the bus-off's silence, the longest: at least the recovery's 128 of
    # the plant's frames (about 7 a tick: 170 ms); how much of the fault's
    # half second the image sees depends on how far it lags the plant
    # (440 ms on a quiet machine, 2.4 s on a loaded one)
    closed = [s for s in silences if s[2] is not None]
    assert closed, silences
    last, safe, back_ms = max(closed, key=lambda s: s[2] - s[0])
    assert back_ms - last >= 150, silences
    assert safe - last <= 101, (last, safe)
    # no command from the ECU on the trace in between (candump -L, 0x200)
    stamps = [float(m.group(1)) for m in re.finditer(r"^\((\d+\.\d+)\) \S+ 200#", log.read_text(), re.M)]
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    assert abs(max(gaps) * 1000 - (back_ms - last)) <= 20, (max(gaps), last, back_ms)
    # the ECU took the safe state off the bus (its inputs timed out) and Charging came back
    assert "SAFE > CHARGING" in out.splitlines()[1], out.splitlines()[1]


def test_the_controllers_tests_pass_on_the_target():
    """hev_ecu::testbench's tests (Table 1's modes, the band interlock, E2E,
    input timeouts, the stored records), built for the Cortex-M4 and run on
    the emulated chip: each reports over semihosting, and the emulator's
    exit status is theirs (a failing one exits 1)."""
    r = subprocess.run(["cargo", "build", "--release", "--features", "target-tests", "--bin", "hev-ecu-target-tests"],
                       cwd=ROOT / "firmware", capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    elf = FW.parent / "hev-ecu-target-tests"
    r = subprocess.run(["qemu-system-arm", "-M", "mps2-an386", "-nographic", "-monitor", "none",
                        "-semihosting-config", "enable=on,target=native", "-kernel", str(elf)],
                       capture_output=True, text=True, timeout=300)
    print(r.stdout)
    assert r.returncode == 0, r.stdout + r.stderr
    results = re.findall(r"^test (\w+) \.\.\. (.*)$", r.stdout, re.M)
    assert len(results) >= 7 and all(res == "ok" for _, res in results), results
    assert "target tests: all passed" in r.stdout


def _reset_tests(*features):
    """Builds and runs bin hev-ecu-reset-tests (with `features`): its output
    and exit status."""
    target = ROOT / "firmware" / "target" / ("-".join(features) or "default")
    cmd = ["cargo", "build", "--release", "--bin", "hev-ecu-reset-tests", "--target-dir", str(target)]
    if features:
        cmd += ["--features", ",".join(features)]
    r = subprocess.run(cmd, cwd=ROOT / "firmware", capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    elf = target / "thumbv7em-none-eabihf" / "release" / "hev-ecu-reset-tests"
    # -icount: each reset lands on the same instruction on every run
    r = subprocess.run(["qemu-system-arm", "-M", "mps2-an386", "-nographic", "-monitor", "none",
                        "-icount", "shift=0", "-semihosting-config", "enable=on,target=native",
                        "-kernel", str(elf)], capture_output=True, text=True, timeout=300)
    return r.stdout + r.stderr, r.returncode


def test_a_thousand_resets_mid_write_never_lose_a_record():
    """#32: the image's records (Fee: two slots per block) after 1,000 resets
    (SYSRESETREQ from SysTick at pseudo-random instants) during fault memory
    writes: every boot reads back the record being written or the one
    before it. Reproducible (-icount): two runs print the same figures. With
    one slot per block, written in place, the first reset loses the record."""
    out, rc = _reset_tests()
    print(out)
    assert rc == 0, out
    m = re.search(r"reset tests: (\d+) resets, (\d+) before a write was acknowledged "
                  r"\((\d+) read the new record back, (\d+) the previous one\); (\d+) records written whole; none lost",
                  out)
    assert m, out
    resets, mid, new, previous, whole = map(int, m.groups())
    assert resets >= 1000 and mid == new + previous
    # the resets landed mid-write, and both outcomes occurred
    assert mid >= 900 and new > 50 and previous > 500, m.group(0)
    assert whole > 500, m.group(0)
    assert _reset_tests()[0] == out, "the same resets on the same instructions"
    out, rc = _reset_tests("one-slot")
    print(out)
    assert rc == 1 and "LOST" in out, out


def test_udsoncan_reads_the_images_dtc_back_clears_it_and_it_stays_cleared_after_a_reset(image, restbus):
    """#29's must-show against the firmware image: the plant falls silent,
    then udsoncan (over the userspace can-isotp stack on the image's SLCAN
    link) reads U0100-87 with its status byte and freeze frame, clears the
    memory, resets the chip with 0x11 (SYSRESETREQ: it boots again from its
    kept records), and finds the memory still empty."""
    import udsoncan
    from udsoncan.client import Client
    from udsoncan.connections import PythonIsoTpConnection
    from hevrig import uds

    r = restbus
    check_plant_timeout(r)
    stack = r.diag_stack()
    with Client(PythonIsoTpConnection(stack), config=uds.client_config(request_timeout=20, p2_timeout=10)) as c:
        version = c.read_data_by_identifier_first(uds.did("SoftwareVersion"))
        assert version.startswith("hev-fw 0.1.0 commit "), version
        dtcs = {d.id: d for d in c.get_dtc_by_status_mask(0xFF).service_data.dtcs}
        assert 0xC10087 in dtcs, [hex(i) for i in dtcs]
        st = dtcs[0xC10087].status
        assert st.confirmed and st.test_failed_this_operation_cycle and not st.test_failed, st.get_byte()
        snap = c.get_dtc_snapshot_by_dtc_number(0xC10087, record_number=1).service_data.dtcs[0]
        ff = {s.did: s.data for s in snap.snapshots}
        assert ff[uds.did("ActiveMode")] == "CHARGING" and ff[uds.did("Soc")] == pytest.approx(50.0, abs=0.1), ff
        c.clear_dtc(0xFFFFFF)
        assert c.get_number_of_dtc_by_status_mask(0xFF).service_data.dtc_count == 0
        r.tolerate_unanswered = True
        c.ecu_reset(udsoncan.services.ECUReset.ResetType.hardReset)
    # the chip boots again (its banner a second time), then the link is opened as after any reset
    end = time.monotonic() + 30
    while sum("hev-ecu-firmware: mps2-an386" in line for line in image.lines) < 2:
        assert time.monotonic() < end, "\n".join(image.lines)
        time.sleep(0.05)
    r.write_raw(b"O\r")
    with Client(PythonIsoTpConnection(r.diag_stack()), config=uds.client_config(request_timeout=20, p2_timeout=10)) as c:
        n = c.get_number_of_dtc_by_status_mask(0x08).service_data.dtc_count
        print("\n".join(image.lines))
        assert n == 0, "no confirmed DTC after the clear and the reset"


def test_udsoncan_reads_u0001_88_after_the_images_link_went_bus_off_and_recovered(image, restbus):
    """The image's link taken bus-off in lockstep (the rig's `!1`): the ECU
    sets U0001-88 (high-speed CAN bus off) and, off the bus, hears nothing:
    the ticks go unanswered. With the fault ended (`!0`) the restbus's
    frames recover the link (128 of them); the ECU's first tick back is
    far ahead of its last, its inputs have timed out, and it goes SAFE, then
    Charging again. udsoncan then reads U0001-88 confirmed, no longer
    failing (ISO 14229-1 D.2: healed, not cleared)."""
    from udsoncan.client import Client
    from udsoncan.connections import PythonIsoTpConnection
    from hevrig import uds

    r = restbus
    r.values.update(ThrottlePedal=5.0, BatterySoc=50.0)
    r.wait_for(lambda d: mode(d) == "CHARGING", timeout=1.0)
    r.tolerate_unanswered = True
    r.ACK_TIMEOUT_S = 0.05  # off the bus it answers no tick: go on quickly
    unanswered = r.unanswered
    r.write_raw(b"!1\r")
    image.wait_line(r"controller bus-off tec 256 bus-offs 1")
    r.wait_ticks(5)
    assert r.unanswered >= unanswered + 4, r.account()
    r.write_raw(b"!0\r")
    image.wait_line(r"controller error-active tec \d+ bus-offs 1")
    r.ACK_TIMEOUT_S = Restbus.ACK_TIMEOUT_S
    r.wait_for(lambda d: mode(d) == "SAFE", timeout=0.5)
    r.wait_for(lambda d: mode(d) == "CHARGING", timeout=2.0)
    with Client(PythonIsoTpConnection(r.diag_stack()), config=uds.client_config(request_timeout=20, p2_timeout=10)) as c:
        dtcs = {d.id: d for d in c.get_dtc_by_status_mask(0xFF).service_data.dtcs}
    assert 0xC00188 in dtcs, [hex(i) for i in dtcs]
    st = dtcs[0xC00188].status
    assert st.confirmed and st.test_failed_this_operation_cycle and not st.test_failed, st.get_byte()


def a2l_measurements(hev):
    """`hev a2l`'s MEASUREMENTs: name, address (extension 0) and size, in
    address order."""
    text = subprocess.run([hev, "a2l"], capture_output=True, text=True, check=True).stdout
    size = {"UBYTE": 1, "UWORD": 2, "ULONG": 4, "FLOAT32_IEEE": 4}
    out = []
    for block in re.findall(r"/begin MEASUREMENT (.*?)/end MEASUREMENT", text, re.S):
        name, kind = block.split()[0], next(w for w in block.split() if w in size)
        out.append((name, int(re.search(r"ECU_ADDRESS (0x[0-9a-fA-F]+)", block).group(1), 16), size[kind]))
    return sorted(out, key=lambda m: m[1])


def status(image, r):
    """The image's status now (a discarded line makes it print one): its
    steps and its step's mean cycle count since boot."""
    n = len(image.lines)
    r.write_raw(b"junk\r")
    end = time.monotonic() + 20
    while True:
        for line in image.lines[n:]:
            m = re.search(r"firmware: (\d+) steps.*step cycles mean (\d+)", line)
            if m:
                return int(m.group(1)), int(m.group(2))
        assert time.monotonic() < end, "\n".join(image.lines[n:])
        time.sleep(0.02)


def test_xcp_on_the_images_slcan_link_connects_uploads_and_runs_every_value_on_the_10ms_task(tmp_path, hev):
    """#30 on the firmware image: the XCP slave in the image over its SLCAN
    link (the restbus plays the master with raw XCP packets: pyxcp cannot
    share the one serial line), in lockstep. CONNECT, GET_ID's EPK,
    SHORT_UPLOAD of Soc at the A2L's address, then a DAQ list of all 21
    live values on the 10 ms event for 200 steps: every ODT of every
    sample in order, the stamps 10 ms apart exactly (lockstep), the UART's
    bytes a step counted for the rate a real 115200-baud line carries. Under
    -icount: the step's instructions with the list running and without."""
    image = Image(tmp_path, lockstep=True, icount=True)
    bus = image.connect()
    r = Restbus(bus, lockstep=True, xcp=True)
    daq = []

    def ask(*cmd, timeout=20):
        r.send(can.Message(arbitration_id=0x7F0, data=bytes(cmd).ljust(8, b"\0"), is_extended_id=False))
        end = time.monotonic() + timeout
        while True:
            t, d = r.xcp_rx.get(timeout=max(0.01, end - time.monotonic()))
            if d[0] >= 0xFE:
                return d
            daq.append((t, d))

    try:
        res = ask(0xFF, 0)  # CONNECT (Part 2, 1.6.1.1.1)
        assert res[0] == 0xFF and res[3] == 8, res.hex()
        res = ask(0xFA, 0)  # GET_ID 0: the EPK's length, the MTA set on it
        n = int.from_bytes(res[4:8], "little")
        epk = b""
        while len(epk) < n:
            epk += ask(0xF5, min(7, n - len(epk)))[1:1 + min(7, n - len(epk))]  # UPLOAD
        assert epk.decode().startswith("hev-fw 0.1.0 commit "), epk
        meas = a2l_measurements(hev)
        assert len(meas) >= 20
        soc = next(m for m in meas if m[0] == "Soc")
        res = ask(0xF4, 4, 0, 0, *soc[1].to_bytes(4, "little"))  # SHORT_UPLOAD
        assert res[0] == 0xFF and abs(struct.unpack("<f", res[1:5])[0] - 50.0) < 0.01, res.hex()
        # every value, packed into ODTs (the first one holds the 4-byte stamp)
        odts, room = [[]], 7 - 4
        for name, addr, size in meas:
            if size > room:
                odts.append([])
                room = 7
            odts[-1].append((addr, size))
            room -= size
        for c in [(0xD6,), (0xD5, 0, 1, 0), (0xD4, 0, 0, 0, len(odts))]:  # FREE_DAQ, ALLOC_DAQ, ALLOC_ODT
            assert ask(*c)[0] == 0xFF
        for i, o in enumerate(odts):
            assert ask(0xD3, 0, 0, 0, i, len(o))[0] == 0xFF  # ALLOC_ODT_ENTRY
        for i, o in enumerate(odts):
            assert ask(0xE2, 0, 0, 0, i, 0)[0] == 0xFF  # SET_DAQ_PTR
            for addr, size in o:
                assert ask(0xE1, 0xFF, size, 0, *addr.to_bytes(4, "little"))[0] == 0xFF  # WRITE_DAQ
        assert ask(0xE0, 0x10, 0, 0, 0, 0, 1, 0)[0] == 0xFF  # SET_DAQ_LIST_MODE: stamps, event 0

        def run(ticks):
            end = r.ticks_done + ticks
            while r.ticks_done < end:
                time.sleep(0.05)
        # the step's instructions over 200 steps without DAQ, then 200 with
        s1 = status(image, r)
        run(200)
        s2 = status(image, r)
        ticks0 = r.ticks_done
        assert ask(0xDE, 1, 0, 0)[0] == 0xFF  # START_STOP_DAQ_LIST start
        run(200)
        s3 = status(image, r)
        assert ask(0xDE, 0, 0, 0)[0] == 0xFF
        ticks = r.ticks_done - ticks0
        assert ask(0xFE)[0] == 0xFF  # DISCONNECT
        # the stack's high-water mark with the slave and its DAQ pools in use
        status(image, r)
    finally:
        r.close()
        bus.shutdown()
        image.stop()
    assert r.error is None, r.error
    pids = [d[0] for _, d in daq]
    assert pids[0] == 0 and len(pids) % len(odts) == 0, pids[:30]
    assert pids == list(range(len(odts))) * (len(pids) // len(odts)), "an ODT lost or out of order"
    stamps = [int.from_bytes(d[1:5], "little") for _, d in daq if d[0] == 0]
    assert {b - a for a, b in zip(stamps, stamps[1:])} == {10_000}, "one sample each 10 ms step"
    samples = len(stamps)
    assert samples >= 150, samples
    # where each value is in its sample's packets: Soc and EngineSpeed are
    # the restbus's (50 %, 800 rpm), EcuTime the ECU's clock at the stamp
    where, at = {}, {}
    for i, o in enumerate(odts):
        off = 1 + (4 if i == 0 else 0)
        for addr, size in o:
            at[addr] = (i, off, size)
            off += size
    for name, addr, size in meas:
        where[name] = at[addr]
    frames = [d for _, d in daq]

    def value(k, name, fmt):
        i, off, size = where[name]
        return struct.unpack(fmt, frames[k * len(odts) + i][off:off + size])[0]
    for k in range(samples):
        assert value(k, "Soc", "<f") == 50.0 and value(k, "EngineSpeed", "<f") == 800.0, k
        assert value(k, "EcuTime", "<I") * 1000 == stamps[k], "the stamp is the step's time"
    # an SLCAN line of a classic frame: 't', 3 id, 1 dlc, 16 data, '\r'
    line_b = 22
    daq_b_per_step = line_b * len(odts)
    def mean(a, b):
        """Instructions a step between two status lines: the core's 25 MHz
        cycles are 40 instructions each under -icount shift=0 (1 ns each),
        as `hev fil --icount` counts them; its means are whole cycles."""
        return 40 * (b[0] * b[1] - a[0] * a[1]) / (b[0] - a[0])
    without, with_daq = mean(s1, s2), mean(s2, s3)
    assert 1_000 < without < with_daq < 1_000_000, (s1, s2, s3)
    stack = max(int(m.group(1)) for m in (re.search(r"stack (\d+) B", s) for s in image.lines) if m)
    ram = static_ram_b(FW)
    assert ram + stack <= 16384, f"{ram} B static + {stack} B of stack is over 16 KiB"
    print(f"image XCP: the step {without:.0f} instructions, {with_daq:.0f} with the DAQ list (its share "
          f"{with_daq - without:.0f}); RAM {ram} B static + {stack} B stack high-water = {ram + stack} B of 16 KiB; EPK {epk.decode()!r}; DAQ of {len(meas)} values in {len(odts)} ODTs, {samples} samples "
          f"over {ticks} lockstep ticks, every ODT in order, stamps 10,000 us apart; "
          f"{daq_b_per_step} B of SLCAN a step for DAQ, against 115 B a 10 ms step at 115200 baud")


def test_hev_fil_secured_is_the_in_process_secured_rig_byte_for_byte(hev, tmp_path):
    """#31 on the image: `hev fil --keys` provisions the emulated chip over
    UDS (RoutineControl 0x0202 on its SLCAN link) and runs Fig. 9's
    synergy run in lockstep. Its trace, every sync and cryptographic PDU
    included, is the in-process rig's under the same keys, byte for byte
    (whose MACs tests/test_secoc.py checks with OpenSSL's CMAC); the plant
    verifies every command the image secured; its stack with SecOC stays in
    the RAM budget."""
    if not FW.exists():
        Image.build()
    keys = tmp_path / "keys.toml"
    subprocess.run([hev, "keys", "new", str(keys)], check=True, capture_output=True)
    log = tmp_path / "fil.log"
    r = subprocess.run([hev, "fil", "synergy", "--image", str(FW), "--keys", str(keys), "--log", str(log),
                        "--t0", str(T0)], capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr + r.stdout
    assert "the image provisioned over UDS (RoutineControl 0x0202), trip counter 1" in r.stdout, r.stdout
    m = re.search(r"ECU_ActuatorCommand (\d+) verified (\d+) refused (\d+) unpaired", r.stdout)
    assert m and m.groups() == ("4000", "0", "0"), r.stdout
    inproc = tmp_path / "inproc"
    subprocess.run([hev, "run", "synergy", "--keys", str(keys), "--log", "--handshake", "--t0", str(T0),
                    "--series", "none", "--out", str(inproc)], check=True, capture_output=True)
    a, b = log.read_text().splitlines(), (inproc / "synergy.log").read_text().splitlines()
    assert sum(" 0C0#" in x for x in a) == 40 and sum(" 220#" in x for x in a) == 4000
    first = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), None)
    assert a == b, f"{len(a)} against {len(b)} lines; first difference at {first}"
    ram = static_ram_b(FW)
    stacks = [int(m.group(1)) for m in (re.search(r"stack (\d+) B", s) for s in r.stdout.splitlines()) if m]
    print(f"secured image: RAM {ram} B static + {max(stacks)} B stack = {ram + max(stacks)} B of 16384")
    assert ram + max(stacks) <= 16384, f"{ram} B static + {max(stacks)} B of stack is over 16 KiB"


def test_udsoncan_provisions_the_images_secoc_keys_and_openssl_verifies_its_sync(image):
    """An end-of-line tool's provisioning against the image, with udsoncan:
    RoutineControl 0x0202 refused in the default session (0x7E), locked
    (0x33), with a short record (0x13) or an erased key (0x31); then the
    three keys taken (trip 1), the results read back without a key, and
    the chip's first ECU_FreshnessSync after it verified with Python's
    `cryptography` under the ECU key (trip 1, reset 1)."""
    import udsoncan
    from cryptography.hazmat.primitives.ciphers import algorithms
    from cryptography.hazmat.primitives.cmac import CMAC
    from udsoncan.client import Client
    from udsoncan.connections import PythonIsoTpConnection
    from udsoncan.exceptions import NegativeResponseException
    from hevrig import uds

    sync_id = DB.get_message_by_name("ECU_FreshnessSync").frame_id
    bus = image.connect()
    r = Restbus(bus, lockstep=True, extra_ids=(sync_id,))
    driver, ecu, plant = os.urandom(16), os.urandom(16), os.urandom(16)
    rid = 0x0202
    # the tester's own P2, not the server's 50 ms from its session response:
    # the emulated chip on a loaded machine answers later than a chip would
    # (missed under stress-ng --cpu 2)
    config = uds.client_config(request_timeout=20, p2_timeout=10, use_server_timing=False)
    try:
        with Client(PythonIsoTpConnection(r.diag_stack()), config=config) as c:
            def refused(call, code):
                with pytest.raises(NegativeResponseException) as e:
                    call()
                assert e.value.response.code == code, e.value.response

            assert c.get_routine_result(rid).service_data.routine_status_record == b"\x00\x00\x00"
            refused(lambda: c.start_routine(rid, data=driver + ecu + plant), 0x7E)
            c.change_session(udsoncan.services.DiagnosticSessionControl.Session.extendedDiagnosticSession)
            refused(lambda: c.start_routine(rid, data=driver + ecu + plant), 0x33)
            c.unlock_security_access(1)
            refused(lambda: c.start_routine(rid, data=driver + ecu), 0x13)
            refused(lambda: c.start_routine(rid, data=driver + bytes(16) + plant), 0x31)
            resp = c.start_routine(rid, data=driver + ecu + plant)
            assert resp.service_data.routine_status_record == b"\x01\x00\x01", resp
            got = c.get_routine_result(rid).service_data.routine_status_record
            assert got == b"\x01\x00\x01" and not any(k in got for k in (driver, ecu, plant)), got
        # the chip's next step (the next PLANT_Sync): the sync of trip 1
        end = time.monotonic() + 30
        sync = None
        while sync is None:
            assert time.monotonic() < end, "no ECU_FreshnessSync after the provisioning:\n" + "\n".join(image.lines)
            with r.lock:
                sync = next((d for _, n, d in r.rx if n == "ECU_FreshnessSync"), None)
            time.sleep(0.05)
        raw = sync.raw
        trip, reset = int.from_bytes(raw[0:2], "little"), int.from_bytes(raw[2:5], "little")
        assert (trip, reset) == (1, 1), (trip, reset)
        fv = (trip << 48) | (reset << 28) | (reset & 3)
        cmac = CMAC(algorithms.AES(ecu))
        cmac.update(sync_id.to_bytes(2, "big") + raw[:5] + fv.to_bytes(8, "big"))
        assert cmac.finalize()[:3] == raw[5:8], "the sync is not authentic under the ECU key"
        image.wait_line(r"SecOC provisioned, trip 1, stack \d+ B")
    finally:
        r.close()
        bus.shutdown()
