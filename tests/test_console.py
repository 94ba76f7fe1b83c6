"""The console as a person uses it: `hev console` in tmux (80x24), keys
sent with send-keys, the screen read with capture-pane."""
import pathlib
import shutil
import subprocess
import time
import uuid

import can


def tmux(*args):
    return subprocess.run(["tmux", *args], capture_output=True, text=True, check=True).stdout


def screen(session):
    return tmux("capture-pane", "-t", session, "-p")


def wait_screen(session, pred, timeout=8.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        s = screen(session)
        if pred(s):
            return s
        time.sleep(0.1)
    raise AssertionError("screen never matched:\n" + screen(session))


def line_value(s, label):
    for line in s.splitlines():
        if f"│{label}" in line or f"║{label}" in line:
            part = line.split("│")[-2] if line.count("│") >= 3 else line
            for field in part.replace(label, "").split():
                try:
                    return float(field)
                except ValueError:
                    continue
    return None


def start(hev, cwd, *args):
    assert shutil.which("tmux"), "tmux: ci/setup installs it"
    session = "hev-" + uuid.uuid4().hex[:8]
    cmd = " ".join([hev, "console", *args]) + "; echo CONSOLE-EXITED rc=$?; sleep 60"
    tmux("new-session", "-d", "-s", session, "-x", "80", "-y", "24", "-c", str(cwd), cmd)
    return session


def test_drive_the_rig_from_the_console(hev, tmp_path):
    inputs = tmp_path / "inputs.log"
    s = start(hev, tmp_path, "--record-inputs", str(inputs))
    try:
        wait_screen(s, lambda x: "LIVE" in x and "ECU mode AUTO" not in x and "Engine" in x)
        # MANUAL, ring band at standstill
        tmux("send-keys", "-t", s, "m")
        for _ in range(8):
            tmux("send-keys", "-t", s, "}")
        wait_screen(s, lambda x: "ECU mode MANUAL" in x and "ring 2000 N" in x)
        # The physical claim, waited for rather than read off an earlier
        # screen: once the ECU's ramped command reaches 2000 N the ring band
        # holds the car, so the shown speed settles at 0.0 km/h (the display
        # resolution). It may creep by 0.1 km/h through the converter while
        # the band is still ramping; a band that never holds fails here.
        wait_screen(s, lambda x: "ring    2000 N" in x and line_value(x, "Vehicle") == 0.0)
        for _ in range(8):
            tmux("send-keys", "-t", s, "{")
        # raise the throttle, request SYNERGY: the mode and the MG speed change
        for _ in range(6):
            tmux("send-keys", "-t", s, "Up")
        tmux("send-keys", "-t", s, "s")
        x = wait_screen(s, lambda x: "Throttle  30.0 %" in x and "ECU mode SYNERGY" in x)
        # The sun turns backwards once the ring outruns the carrier (about
        # 26 km/h, 11 s of simulated time at the console's real-time pace):
        # at launch the MG reacts the carrier while turning forwards.
        x = wait_screen(
            s, lambda x: (line_value(x, "MG") or 0) < -50 and (line_value(x, "Vehicle") or 0) > 1, timeout=40.0
        )
        assert "Cmd: MG REVERSE" in x
        # record a trace for a moment
        tmux("send-keys", "-t", s, "r")
        wait_screen(s, lambda x: "REC" in x)
        # wait on the trace itself: its first buffer (8 KiB, some 200 frames) reached the file
        end = time.monotonic() + 8
        while not any(p.stat().st_size > 0 for p in tmp_path.glob("console-*.log")):
            assert time.monotonic() < end, "the trace never grew"
            time.sleep(0.05)
        tmux("send-keys", "-t", s, "r")
        x = wait_screen(s, lambda x: "trace saved" in x)
        tmux("send-keys", "-t", s, "q")
        x = wait_screen(s, lambda x: "CONSOLE-EXITED rc=0" in x)
        assert "ECU mode" not in x, "the terminal is restored (alternate screen left)"
    finally:
        subprocess.run(["tmux", "kill-session", "-t", s], capture_output=True)
    traces = list(pathlib.Path(tmp_path).glob("console-*.log"))
    assert len(traces) == 1
    msgs = list(can.LogReader(str(traces[0])))
    assert {0x100, 0x200, 0x300} <= {m.arbitration_id for m in msgs}
    sent = list(can.LogReader(str(inputs)))
    assert sent and {m.arbitration_id for m in sent} == {0x100, 0x101}


def monitor_row(s, id_hex):
    """(count, Hz, period ms, jitter ms) of a bus-monitor row, or None."""
    for line in s.splitlines():
        cells = line.strip("│").split()
        if cells and cells[0] == id_hex and len(cells) >= 7:
            return int(cells[2]), float(cells[3]), float(cells[4]), float(cells[5])
    return None


def test_the_bus_monitor_counts_filters_and_pauses(hev, tmp_path):
    s = start(hev, tmp_path)
    try:
        wait_screen(s, lambda x: "LIVE" in x and "Engine" in x)
        tmux("send-keys", "-t", s, "b")
        x = wait_screen(s, lambda x: "Bus monitor" in x and monitor_row(x, "300") is not None)
        # PLANT_Engine at its DBC cycle of 10 ms: about 100 Hz over the window
        # (the in-process rig catches up with the wall clock in bursts)
        x = wait_screen(s, lambda x: (r := monitor_row(x, "300")) is not None and 60 <= r[1] <= 140, timeout=10)
        n0 = monitor_row(x, "300")[0]
        wait_screen(s, lambda x: (monitor_row(x, "300") or (0,))[0] > n0)
        # the bytes that change are highlighted: PLANT_Engine's counter and CRC
        # change every frame, so its row carries a colour escape in its data;
        # DRIVER_Environment's bytes (counter and CRC aside) never change
        styled = tmux("capture-pane", "-t", s, "-p", "-e").splitlines()
        row = next(l for l in styled if l.lstrip("│").startswith("300 Engine"))
        assert "\x1b[" in row, row  # the changed bytes styled (on yellow); nothing else in the row is
        plain = next(l for l in styled if "│Engine" in l)
        assert "\x1b[" not in plain, plain  # the car panel's line, as a control: no styling
        # only the ECU's frames: node ECU, no plant rows
        tmux("send-keys", "-t", s, "n")
        tmux("send-keys", "-t", s, "n")
        x = wait_screen(s, lambda x: "node ECU" in x and monitor_row(x, "200") is not None)
        assert monitor_row(x, "300") is None, x
        # paused: the rows stand still while the bus goes on
        tmux("send-keys", "-t", s, "p")
        a = wait_screen(s, lambda x: "PAUSED" in x)
        frozen = monitor_row(a, "200")
        time.sleep(0.5)  # the display must not change over a real half second
        assert monitor_row(screen(s), "200") == frozen
        tmux("send-keys", "-t", s, "p")
        wait_screen(s, lambda x: "PAUSED" not in x and (monitor_row(x, "200") or (0,))[0] > frozen[0])
        # back to the charts: a legend and a labelled time axis at 80x24
        tmux("send-keys", "-t", s, "b")
        x = wait_screen(s, lambda x: "speeds, rpm" in x and "engine" in x and " s" in x.split("speeds, rpm")[1])
        tmux("send-keys", "-t", s, "q")
        wait_screen(s, lambda x: "CONSOLE-EXITED rc=0" in x)
    finally:
        subprocess.run(["tmux", "kill-session", "-t", s], capture_output=True)
