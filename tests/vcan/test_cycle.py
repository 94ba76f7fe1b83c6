"""A drive cycle on the bus: UDDS's first 170 s (two launches, a stop of
38 s with the engine stopped, 1.5 m/s² accelerations; the whole cycle
takes some 15 min under emulation) in lockstep between `hev plant` and
`hev ecu` on vcan0, two processes, against the same run on the in-process
bus: the same frames, payloads and order in every 10 ms tick (the
lockstep's own PLANT_Sync / ECU_SyncAck handshake excepted), and the same
CSV byte for byte."""
import hashlib
import subprocess

import can

from conftest import CHANNEL, DB, HEV
from test_rig import ecu_proc, stop

T0 = 1765000000
SYNC_IDS = {0x080, 0x081}  # PLANT_Sync, ECU_SyncAck: lockstep only


def frames(trace):
    """(10 ms tick, id, payload) of every frame but the handshake, in order."""
    out = []
    for m in can.LogReader(str(trace)):
        if m.arbitration_id in SYNC_IDS:
            continue
        tick = round((m.timestamp - T0) * 1e6) // 10_000
        out.append((tick, m.arbitration_id, bytes(m.data)))
    return out


def test_a_cycle_in_lockstep_on_vcan0_equals_the_in_process_run(tmp_path):
    scen = tmp_path / "udds-170.toml"
    scen.write_text('name = "udds-170"\nduration_s = 170.0\ninitial_soc_pct = 55.0\nmode_request = "AUTO"\n'
                    'grade_pct = 0.0\nwind_speed_mps = 0.0\ncycle = "udds"\n')
    ecu = ecu_proc(tmp_path, "--lockstep")
    bus_log, bus_csv = tmp_path / "bus.log", tmp_path / "bus.csv"
    r = subprocess.run([str(HEV), "plant", str(scen), "--can", CHANNEL, "--lockstep", "--t0", str(T0),
                        "--log", str(bus_log), "--csv", str(bus_csv)], capture_output=True, text=True, timeout=1200)
    stop(ecu)
    assert r.returncode == 0, r.stderr
    assert "0 ticks unanswered" in r.stdout, r.stdout
    ref = tmp_path / "inproc"
    subprocess.run([str(HEV), "run", str(scen), "--out", str(ref), "--log", "--t0", str(T0)], check=True,
                   capture_output=True, timeout=600)
    a, b = frames(bus_log), frames(ref / "udds-170.log")
    assert len(a) == len(b) > 150_000, (len(a), len(b))
    first = next((k for k, (x, y) in enumerate(zip(a, b)) if x != y), None)
    assert first is None, f"first difference at frame {first}: bus {a[first]}, in process {b[first]}"
    digest = lambda p: hashlib.sha256(p.read_bytes()).hexdigest()  # noqa: E731
    assert digest(bus_csv) == digest(ref / "udds-170.csv")
    # the ECU stopped the engine at the stops and launched in ICE only
    cmd = DB.get_message_by_frame_id(0x200)
    modes = {str(cmd.decode(d, decode_choices=True)["CmdActiveMode"]) for _, i, d in a if i == 0x200}
    assert {"ENGINE_STOP", "ICE_ONLY"} <= modes, modes
