"""The rig as users run it: `hev ecu` and `hev plant` as two processes on
vcan0, decoded with cantools; traces read by python-can and replayed with
can-utils' canplayer and python-can; each process surviving the other."""
import csv
import os
import signal
import subprocess
import time

import can
import pytest

from conftest import CHANNEL, DB, HEV, open_bus, wait_ready

SCENARIOS = {
    "engine-drive": dict(engine=(1400, 1600), mode="ICE_ONLY"),
    "recharge": dict(engine=(1000, 1200), mg=(3300 * 0.95, 3300 * 1.05), mode="CHARGING"),
    "synergy": dict(engine=(1400, 1650), mg_negative=True, mode="SYNERGY"),
}


def settled(csv_path, col, until_s=None):
    rows = [r for r in csv.DictReader(open(csv_path)) if until_s is None or float(r["time_s"]) <= until_s + 1e-9]
    tail = rows[-len(rows) // 10 :]
    return sum(float(r[col]) for r in tail) / len(tail)


def ecu_proc(tmp_path, *extra):
    p = subprocess.Popen([str(HEV), "ecu", "--can", CHANNEL, "--storage", str(tmp_path / "nvm"), *extra],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_ready(p)
    return p


def stop(p):
    if p.poll() is None:
        p.terminate()
    out, err = p.communicate(timeout=10)
    return out + err


def modes_in(trace):
    seq = []
    for msg in can.LogReader(str(trace)):
        if msg.arbitration_id == 0x200:
            m = str(DB.get_message_by_frame_id(0x200).decode(msg.data, decode_choices=True)["CmdActiveMode"])
            if not seq or seq[-1] != m:
                seq.append(m)
    return seq


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_paper_scenario_end_to_end_in_lockstep(name, tmp_path):
    want = SCENARIOS[name]
    ecu = ecu_proc(tmp_path, "--lockstep")
    trace, out_csv = tmp_path / "trace.log", tmp_path / "run.csv"
    r = subprocess.run([str(HEV), "plant", name, "--can", CHANNEL, "--lockstep", "--log", str(trace), "--csv", str(out_csv)],
                       capture_output=True, text=True, timeout=600)
    stop(ecu)
    assert r.returncode == 0, r.stderr
    print(r.stdout)
    assert "0 ticks unanswered" in r.stdout
    # the ECU chose the paper's mode, seen in its frames decoded by cantools
    assert modes_in(trace)[-1] == want["mode"], modes_in(trace)
    eng = settled(out_csv, "engine_speed_rpm")
    assert want["engine"][0] <= eng <= want["engine"][1], eng
    mg = settled(out_csv, "mg_speed_rpm")
    if "mg" in want:
        assert want["mg"][0] <= mg <= want["mg"][1], mg
    if want.get("mg_negative"):
        assert mg < 0
    # same as the in-process bus (lockstep is deterministic)
    subprocess.run([str(HEV), "run", name, "--out", str(tmp_path / "inproc")], check=True, capture_output=True)
    ref = tmp_path / "inproc" / f"{name}.csv"
    for col in ["engine_speed_rpm", "mg_speed_rpm", "vehicle_speed_kph", "soc_pct"]:
        a, b = settled(out_csv, col), settled(ref, col)
        assert abs(a - b) <= 0.005 * max(abs(b), 1.0) + 0.5, (col, a, b)


def test_trace_is_read_by_python_can_and_replayed_by_canplayer(tmp_path):
    ecu = ecu_proc(tmp_path, "--lockstep")
    trace = tmp_path / "trace.log"
    scen = tmp_path / "short.toml"
    scen.write_text('name = "short"\nduration_s = 1.0\ninitial_soc_pct = 50.0\nmode_request = "AUTO"\n'
                    'throttle = [[0.0, 5.0]]\ngrade_pct = 0.0\nwind_speed_mps = 0.0\n')
    subprocess.run([str(HEV), "plant", str(scen), "--can", CHANNEL, "--lockstep", "--log", str(trace)], check=True,
                   capture_output=True, timeout=120)
    stop(ecu)
    msgs = list(can.LogReader(str(trace)))
    assert len(msgs) > 500
    assert {m.arbitration_id for m in msgs} >= {0x080, 0x081, 0x100, 0x200, 0x300, 0x308}
    # canplayer sends it back onto vcan0; candump -L captures the same frames
    cap = tmp_path / "cap.log"
    dump = subprocess.Popen(["candump", "-L", CHANNEL], stdout=open(cap, "w"))
    time.sleep(0.3)
    subprocess.run(["canplayer", "-I", str(trace)], check=True, timeout=60)
    time.sleep(0.3)
    dump.send_signal(signal.SIGINT)
    dump.wait(5)
    got = [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(cap))]
    assert got == [(m.arbitration_id, bytes(m.data)) for m in msgs]


def test_replayed_driver_inputs_reproduce_the_run(tmp_path):
    """A real-time run is recorded; its DRIVER frames are replayed with
    python-can (can.MessageSync) into a fresh ECU and a plant that leaves
    the driving to the bus: same mode sequence, settled values within tolerance."""
    scen = tmp_path / "two-modes.toml"
    scen.write_text('name = "two-modes"\nduration_s = 8.0\ninitial_soc_pct = 50.0\nmode_request = "AUTO"\n'
                    'throttle = [[0.0, 5.0], [4.0, 30.0]]\ngrade_pct = 0.0\nwind_speed_mps = 0.0\n')
    ecu = ecu_proc(tmp_path)
    rec, rec_csv = tmp_path / "rec.log", tmp_path / "rec.csv"
    subprocess.run([str(HEV), "plant", str(scen), "--can", CHANNEL, "--log", str(rec), "--csv", str(rec_csv)], check=True,
                   capture_output=True, timeout=120)
    stop(ecu)
    inputs = tmp_path / "driver.log"
    with open(rec) as f, open(inputs, "w") as g:
        for line in f:
            if " 100#" in line or " 101#" in line:
                g.write(line)
    # The replaying plant stops 0.5 s before the replay does, so the ECU never
    # sees the driver go quiet; the runs are compared at that time.
    short = tmp_path / "two-modes-short.toml"
    short.write_text(scen.read_text().replace("duration_s = 8.0", "duration_s = 7.5"))
    ecu = ecu_proc(tmp_path / "second")
    plant = subprocess.Popen([str(HEV), "plant", str(short), "--can", CHANNEL, "--no-driver", "--log", str(tmp_path / "rep.log"),
                              "--csv", str(tmp_path / "rep.csv")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    bus = open_bus()
    # Start the replay once the plant is on the bus (its first frame), so the
    # replayed inputs cover its whole run however long it took to start.
    bus.set_filters([{"can_id": 0x300, "can_mask": 0x7FF, "extended": False}])
    deadline = time.monotonic() + 15
    while (m := bus.recv(0.5)) is None or m.arbitration_id != 0x300:
        assert time.monotonic() < deadline, "the plant never came on the bus"
    bus.set_filters([{"can_id": 0x7FF, "can_mask": 0x7FF, "extended": False}])
    # A replayer must keep time: real-time scheduling, so that a busy
    # (emulated) machine does not stall it past the ECU's 60 ms driver timeout.
    old = os.sched_getscheduler(0), os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
    except PermissionError:
        pass
    try:
        for msg in can.MessageSync(can.LogReader(str(inputs))):
            bus.send(msg)
    finally:
        os.sched_setscheduler(0, old[0], old[1])
    bus.shutdown()
    plant.wait(60)
    stop(ecu)
    def table1(seq):
        out = []
        for m in seq:
            if m in ("CHARGING", "ICE_ONLY", "SYNERGY") and (not out or out[-1] != m):
                out.append(m)
        return out

    assert table1(["STARTUP", "CHARGING", "SYNERGY", "SAFE", "SYNERGY"]) == ["CHARGING", "SYNERGY"]

    seq_rec, seq_rep = modes_in(rec), modes_in(tmp_path / "rep.log")
    # AUTO: Charging at the standstill, the launch at 30 % in ICE only
    assert table1(seq_rec) == table1(seq_rep) == ["CHARGING", "ICE_ONLY"], (seq_rec, seq_rep)
    # A safe-state episode after start-up is accepted only where the ECU
    # itself reports missed real-time deadlines (an overloaded, emulated
    # machine): then it is the right reaction, not a replay difference.
    for name, seq, trace in (("recorded", seq_rec, rec), ("replayed", seq_rep, tmp_path / "rep.log")):
        if "SAFE" in seq[seq.index("CHARGING"):]:
            why = why_safe_after_charging(trace)
            assert why and why.get("FaultDeadlineMiss"), (name, seq, why)
    # The replay starts a moment after the plant: compare the runs at the same
    # time after the ECU's switch to ICE_ONLY, not at the same plant time.
    # The two runs are aligned only to within ALIGN_S: the switch is seen at
    # 10 ms ticks, and the replayed frames jitter on a loaded (emulated)
    # machine. A signal still moving is compared with a tolerance that
    # includes how far it moves in ALIGN_S (measured on the recording).
    t_rec, t_rep = switch_time(rec, "ICE_ONLY"), switch_time(tmp_path / "rep.log", "ICE_ONLY")
    for col in ["engine_speed_rpm", "mg_speed_rpm", "vehicle_speed_kph"]:
        a, b = value_at(tmp_path / "rep.csv", col, t_rep + 2.5), value_at(rec_csv, col, t_rec + 2.5)
        drift = max(abs(value_at(rec_csv, col, t_rec + 2.5 + d) - b) for d in (-ALIGN_S, ALIGN_S))
        assert abs(a - b) <= 0.03 * max(abs(b), 1.0) + 1.0 + drift, (col, a, b, drift, t_rec, t_rep)


ALIGN_S = 0.1


def switch_time(trace, to_mode):
    """Seconds from a trace's first frame to the first ECU command in `to_mode`."""
    t0 = None
    for msg in can.LogReader(str(trace)):
        t0 = msg.timestamp if t0 is None else t0
        if msg.arbitration_id == 0x200:
            if str(DB.get_message_by_frame_id(0x200).decode(msg.data, decode_choices=True)["CmdActiveMode"]) == to_mode:
                return msg.timestamp - t0
    raise AssertionError(f"no {to_mode} in {trace}")


def value_at(csv_path, col, t_s, window_s=0.2):
    rows = [r for r in csv.DictReader(open(csv_path)) if t_s - window_s <= float(r["time_s"]) <= t_s]
    return sum(float(r[col]) for r in rows) / len(rows)


def why_safe_after_charging(trace):
    """The ECU's fault bits in its first SAFE status after it was CHARGING."""
    charged = False
    for msg in can.LogReader(str(trace)):
        if msg.arbitration_id == 0x210:
            st = DB.get_message_by_frame_id(0x210).decode(msg.data, decode_choices=True)
            mode = str(st["ActiveMode"])
            charged = charged or mode == "CHARGING"
            if charged and mode == "SAFE":
                return {k: v for k, v in st.items() if k.startswith("Fault") and v}
    return None


def status_source(bus, timeout=2.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = bus.recv(0.1)
        if msg is not None and msg.arbitration_id == 0x308:
            return str(DB.get_message_by_frame_id(0x308).decode(msg.data, decode_choices=True)["ActuatorSource"])
    return None


def ecu_mode(bus, timeout=2.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        msg = bus.recv(0.1)
        if msg is not None and msg.arbitration_id == 0x200:
            return str(DB.get_message_by_frame_id(0x200).decode(msg.data, decode_choices=True)["CmdActiveMode"])
    return None


def test_each_process_survives_the_other(tmp_path):
    bus = open_bus()
    ecu = ecu_proc(tmp_path)
    plant = subprocess.Popen([str(HEV), "plant", "synergy", "--can", CHANNEL], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 5
    while ecu_mode(bus) != "SYNERGY":
        assert time.monotonic() < deadline, "no SYNERGY"
    assert status_source(bus) == "ECU"
    # kill the plant: the ECU is safe within 100 ms of the plant's last
    # frame. Timed on the kernel's receive stamps of the frames themselves
    # (the plant's last, the ECU's first SAFE command), not on this
    # observer's clock: on a loaded machine the test reads its queue late.
    # A socket of its own, filtered to those frames, so that its queue
    # cannot overflow while the test is not reading.
    watch = can.interface.Bus(interface="socketcan", channel=CHANNEL, receive_own_messages=False,
                              can_filters=[{"can_id": 0x200, "can_mask": 0x7FF, "extended": False},
                                           {"can_id": 0x300, "can_mask": 0x7F0, "extended": False}])
    seen, last_plant, t_safe = {}, None, None
    while last_plant is None:  # a plant frame on this socket before the kill
        msg = watch.recv(1.0)
        assert msg is not None, "nothing on the watch socket"
        if msg.arbitration_id != 0x200:
            last_plant = msg.timestamp
    plant.send_signal(signal.SIGKILL)
    plant.wait()
    end = time.monotonic() + 3
    while t_safe is None:
        assert time.monotonic() < end, f"the ECU never went SAFE; frames seen {seen}"
        msg = watch.recv(0.1)
        if msg is None:
            continue
        seen[msg.arbitration_id] = seen.get(msg.arbitration_id, 0) + 1
        if msg.arbitration_id != 0x200:
            last_plant = msg.timestamp
        elif last_plant is not None:
            mode = DB.get_message_by_frame_id(0x200).decode(msg.data, decode_choices=True)["CmdActiveMode"]
            if str(mode) == "SAFE":
                t_safe = msg.timestamp
    watch.shutdown()
    assert t_safe - last_plant < 0.1, f"SAFE {1000 * (t_safe - last_plant):.0f} ms after the plant's last frame"
    print(f"SAFE {1000 * (t_safe - last_plant):.1f} ms after the plant's last frame")
    # restart it: it rejoins and the ECU recovers
    plant = subprocess.Popen([str(HEV), "plant", "synergy", "--can", CHANNEL], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 5
    while ecu_mode(bus) != "SYNERGY":
        assert time.monotonic() < deadline, "the ECU did not recover"
    # kill the ECU: the plant applies its safe defaults, then resumes
    ecu.send_signal(signal.SIGKILL)
    ecu.wait()
    deadline = time.monotonic() + 2
    while status_source(bus) != "SAFE_DEFAULTS":
        assert time.monotonic() < deadline
    ecu = ecu_proc(tmp_path)
    deadline = time.monotonic() + 5
    while status_source(bus) != "ECU":
        assert time.monotonic() < deadline, "the plant did not take the ECU back"
    assert plant.poll() is None
    plant.send_signal(signal.SIGTERM)
    plant.wait(5)
    stop(ecu)
    bus.shutdown()


def test_the_ecu_keeps_its_records_in_the_state_folder_not_where_it_was_started(tmp_path):
    cwd, state = tmp_path / "started-here", tmp_path / "state"
    cwd.mkdir()
    # no plant: the inputs time out and the fault memory is written
    r = subprocess.run([str(HEV), "ecu", "--can", CHANNEL, "--duration-s", "2"], cwd=cwd, capture_output=True,
                       text=True, timeout=60, env={**os.environ, "XDG_STATE_HOME": str(state)})
    assert r.returncode == 0, r.stderr
    assert f"records in {state / 'hev' / 'ecu'}" in r.stderr, r.stderr
    assert (state / "hev" / "ecu" / "faults.bin").exists(), list(state.rglob("*"))
    assert list(cwd.iterdir()) == [], "nothing in the folder it was started in"
