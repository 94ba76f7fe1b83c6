"""`hev console --can vcan0` in tmux against the ECU and plant processes:
it is the only DRIVER node; a silent bus shows as such."""
import subprocess
import sys
import pathlib
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent))
from test_console import line_value, start, tmux, wait_screen  # noqa: E402

from conftest import CHANNEL, DB, HEV  # noqa: E402


def test_console_drives_the_processes_on_vcan0_and_shows_a_silent_bus(tmp_path):
    s = start(str(HEV), tmp_path, "--can", CHANNEL)
    procs = []
    try:
        x = wait_screen(s, lambda x: "BUS SILENT" in x)
        assert line_value(x, "Engine") is None, "no frozen numbers on a silent bus"
        procs.append(subprocess.Popen([str(HEV), "ecu", "--can", CHANNEL, "--storage", str(tmp_path / "nvm")],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        plant_err = open(tmp_path / "plant.err", "w")
        # the plant outlasts the test (the built-in synergy run is only 40 s)
        scen = tmp_path / "long.toml"
        scen.write_text('name = "long"\nduration_s = 300.0\ninitial_soc_pct = 50.0\nmode_request = "AUTO"\n'
                        'throttle = [[0.0, 0.0]]\ngrade_pct = 0.0\nwind_speed_mps = 0.0\n')
        procs.append(subprocess.Popen([str(HEV), "plant", str(scen), "--can", CHANNEL, "--no-driver"],
                                      stdout=plant_err, stderr=plant_err))
        wait_screen(s, lambda x: "LIVE" in x and (line_value(x, "Engine") or 0) > 500, timeout=15)
        for _ in range(6):
            tmux("send-keys", "-t", s, "Up")
        tmux("send-keys", "-t", s, "s")
        # The sun turns backwards once the ring outruns the carrier: about
        # 11 s of simulated time into Synergy, at the plant's real-time pace.
        try:
            wait_screen(s, lambda x: "ECU mode SYNERGY" in x and (line_value(x, "MG") or 0) < -50, timeout=45)
        except AssertionError:
            print("plant:", (tmp_path / "plant.err").read_text(), "alive:", procs[1].poll() is None)
            raise
        # the plant goes away: the console says so, the ECU is safe
        procs[1].kill()
        # the plant's E2E-protected frames (an unsecured plant sends no SecOC PDU)
        n_plant = sum(1 for m in DB.messages if m.senders == ["PLANT"] and m.cycle_time and m.name != "PLANT_Sync"
                      and "E2EDataId" in m.dbc.attributes)
        wait_screen(s, lambda x: "ECU mode SAFE" in x and f"Timed out ({n_plant}): Engine," in x, timeout=10)
        tmux("send-keys", "-t", s, "q")
        wait_screen(s, lambda x: "CONSOLE-EXITED rc=0" in x)
    finally:
        subprocess.run(["tmux", "kill-session", "-t", s], capture_output=True)
        for p in procs:
            p.kill()
            p.wait()
