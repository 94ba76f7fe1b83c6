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
