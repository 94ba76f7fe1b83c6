"""`hev console --can vcan0` in tmux against the ECU and plant processes:
it is the only DRIVER node; a silent bus shows as such."""
import subprocess
import sys
import pathlib
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))
from test_console import line_value, start, tmux, wait_screen  # noqa: E402

from conftest import CHANNEL, HEV  # noqa: E402


def test_console_drives_the_processes_on_vcan0_and_shows_a_silent_bus(tmp_path):
    s = start(str(HEV), tmp_path, "--can", CHANNEL)
    procs = []
    try:
        x = wait_screen(s, lambda x: "BUS SILENT" in x)
        assert line_value(x, "Engine") is None, "no frozen numbers on a silent bus"
        procs.append(subprocess.Popen([str(HEV), "ecu", "--can", CHANNEL, "--storage", str(tmp_path / "nvm")],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        plant_err = open(tmp_path / "plant.err", "w")
        procs.append(subprocess.Popen([str(HEV), "plant", "synergy", "--can", CHANNEL, "--no-driver"],
                                      stdout=plant_err, stderr=plant_err))
        wait_screen(s, lambda x: "LIVE" in x and (line_value(x, "Engine") or 0) > 500, timeout=15)
        for _ in range(6):
            tmux("send-keys", "-t", s, "Up")
        tmux("send-keys", "-t", s, "s")
        try:
            wait_screen(s, lambda x: "ECU mode SYNERGY" in x and (line_value(x, "MG") or 0) < -50, timeout=20)
        except AssertionError:
            print("plant:", (tmp_path / "plant.err").read_text(), "alive:", procs[1].poll() is None)
            raise
        # the plant goes away: the console says so, the ECU is safe
        procs[1].kill()
        wait_screen(s, lambda x: "ECU mode SAFE" in x and "Timed out (9): Engine," in x, timeout=10)
        tmux("send-keys", "-t", s, "q")
        wait_screen(s, lambda x: "CONSOLE-EXITED rc=0" in x)
    finally:
        subprocess.run(["tmux", "kill-session", "-t", s], capture_output=True)
        for p in procs:
            p.kill()
            p.wait()
