"""SecOC on vcan0 (#31): `hev ecu --keys` and `hev plant --keys` as two
processes, and an attacker that is a separate node (python-can on its own
socket, without the keys).

- Lockstep: the secured trace is, byte for byte, the in-process rig's with
  the same keys (`hev run --keys --log --handshake`): every PDU and sync the
  same bits on a real bus.
- The attacker on the bus, the two processes in lockstep (so that the
  emulated machine's stalls, which time inputs out in real time with or
  without an attacker, docs/robustness.md, do not decide the modes):
  forged ECU_ActuatorCommands with a valid E2E CRC and the next counter,
  replays of captured genuine pairs, then a random-MAC flood of
  DRIVER_Commands at the bus's rate. The plant applies none of the forged
  commands (PLANT_Brakes reports the bands it applies), the ECU holds its
  mode and sets U0455-83, and both processes count every refusal. Then the
  ECU restarts (a power cycle: the next trip from its records) and the
  captured pairs replayed again are refused.
"""
import os
import random
import re
import subprocess
import threading
import time

import can

from conftest import CHANNEL, DB, HEV, open_bus, wait_ready
from p11 import protect
from test_rig import stop

ACT, ACT_AUTH, DRV, DRV_AUTH = 0x200, 0x220, 0x100, 0x110
BRAKES = DB.get_message_by_name("PLANT_Brakes")
STATUS = DB.get_message_by_name("ECU_Status")


def keys(tmp_path):
    k = tmp_path / "keys.toml"
    subprocess.run([str(HEV), "keys", "new", str(k)], check=True, capture_output=True)
    return k


def secured_ecu(tmp_path, k, *extra):
    rt = ["--rt-priority", "20"] if os.geteuid() == 0 else []
    p = subprocess.Popen([str(HEV), "ecu", "--can", CHANNEL, "--storage", str(tmp_path / "nvm"), "--keys", str(k),
                          *rt, *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_ready(p)
    return p


def test_a_secured_lockstep_trace_is_the_in_process_rigs(tmp_path):
    k = keys(tmp_path)
    ecu = secured_ecu(tmp_path, k, "--lockstep")
    trace = tmp_path / "vcan.log"
    r = subprocess.run([str(HEV), "plant", "synergy", "--can", CHANNEL, "--lockstep", "--keys", str(k), "--t0", "1765000000",
                        "--log", str(trace)], capture_output=True, text=True, timeout=600)
    out = stop(ecu)
    assert r.returncode == 0, r.stderr
    assert " 0 ticks unanswered" in r.stdout, r.stdout
    m = re.search(r"ECU_ActuatorCommand (\d+) verified (\d+) refused", r.stdout)
    assert m and int(m.group(1)) >= 3999 and m.group(2) == "0", r.stdout
    assert re.search(r"PLANT_Battery (\d+) verified 0 refused", out), out
    inproc = tmp_path / "inproc"
    subprocess.run([str(HEV), "run", "synergy", "--keys", str(k), "--log", "--handshake", "--t0", "1765000000",
                    "--series", "none", "--out", str(inproc)], check=True, capture_output=True)
    a, b = trace.read_text().splitlines(), (inproc / "synergy.log").read_text().splitlines()
    assert sum(1 for line in a if " 220#" in line) >= 3999
    first = next((i for i, (x, y) in enumerate(zip(a, b)) if x != y), None)
    assert a == b, f"{len(a)} against {len(b)} lines; first difference at {first}: {a[first] if first is not None else ''}"


class Watch:
    """The bus as another node sees it: the genuine pairs (the first
    ECU_ActuatorCommand after each sync, with its PDU), the bands the plant
    reports applying, the ECU's modes. Its socket takes only those four IDs
    (a kernel filter): the flood does not reach it, so it loses no status."""

    def __init__(self):
        self.bus = open_bus([ACT, ACT_AUTH, BRAKES.frame_id, STATUS.frame_id])
        self.pairs, self.max_band_n, self.modes = [], 0.0, []
        self.last_counter, self.frames = 0, 0
        self.attacking = threading.Event()
        self.stop = threading.Event()
        self.t = threading.Thread(target=self._run, daemon=True)
        self.t.start()

    def _run(self):
        pending = None
        while not self.stop.is_set():
            m = self.bus.recv(0.1)
            if m is None:
                continue
            self.frames += 1
            i, d = m.arbitration_id, bytes(m.data)
            if i == ACT:
                pending = d
                self.last_counter = d[1] & 0x0F
            elif i == ACT_AUTH and pending is not None:
                if len(self.pairs) < 50:
                    self.pairs.append((pending, d))
                pending = None
            elif i == BRAKES.frame_id and self.attacking.is_set():
                v = BRAKES.decode(d)
                self.max_band_n = max(self.max_band_n, v["SunBandForce"], v["RingBandForce"])
            elif i == STATUS.frame_id:
                self.modes.append(str(STATUS.decode(d, decode_choices=True)["ActiveMode"]))

    def close(self):
        self.stop.set()
        self.t.join()
        self.bus.shutdown()


def frame(i, d):
    return can.Message(arbitration_id=i, data=d, is_extended_id=False)


def test_an_attacker_on_vcan0_moves_nothing_and_is_counted(tmp_path, capsys):
    k = keys(tmp_path)
    ecu = secured_ecu(tmp_path, k, "--lockstep")
    # Fig. 9's synergy run, long enough for the attacks in lockstep
    long_run = tmp_path / "synergy-long.toml"
    long_run.write_text('name = "synergy-long"\nduration_s = 3000.0\ninitial_soc_pct = 50.0\n'
                        'mode_request = "SYNERGY"\nthrottle = [[0.0, 30.0]]\ngrade_pct = 0.0\nwind_speed_mps = 0.0\n')
    plant = subprocess.Popen([str(HEV), "plant", str(long_run), "--can", CHANNEL, "--lockstep", "--keys", str(k)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    watch, attacker = Watch(), open_bus()
    rng = random.Random(31)
    sent = {"forged": 0, "replayed": 0, "flood": 0}
    try:
        # Synergy from about 6 s: both bands released
        deadline = time.monotonic() + 60
        while watch.modes[-1:] != ["SYNERGY"] or len(watch.pairs) < 10:
            assert time.monotonic() < deadline and plant.poll() is None, (watch.modes[-5:], plant.poll())
            time.sleep(0.1)
        watch.attacking.set()
        attack_from = len(watch.modes)
        # 1. forged commands: both bands at 8000 N, full throttle, a valid
        # E2E CRC and the counter after the ECU's, a made-up PDU; 3 s at 100 Hz
        act = DB.get_message_by_name("ECU_ActuatorCommand")
        for _ in range(300):
            c = (watch.last_counter + 1) % 15
            body = act.encode({"ECU_ActuatorCommand_Crc": 0, "ECU_ActuatorCommand_Counter": 0,
                               "SunBandForceCmd": 8000, "RingBandForceCmd": 8000, "EngineThrottleCmd": 100,
                               "MgSwitchCmd": 0, "EngineRunCmd": 1, "CmdActiveMode": 4, "LockupClutchForceCmd": 0})
            data = protect(act.dbc.attributes["E2EDataId"].value, c, body)
            attacker.send(frame(ACT, data))
            attacker.send(frame(ACT_AUTH, bytes([c, rng.randrange(256)]) + rng.randbytes(3) + bytes(3)))
            sent["forged"] += 1
            time.sleep(0.01)
        # 2. the genuine pairs captured at the start, replayed for 2 s
        for n in range(200):
            a, p = watch.pairs[n % len(watch.pairs)]
            attacker.send(frame(ACT, a))
            attacker.send(frame(ACT_AUTH, p))
            sent["replayed"] += 1
            time.sleep(0.01)
        # 3. a random-MAC flood of DRIVER_Commands (full throttle, MANUAL with
        # both bands) at the bus's rate: 3,700 frames of 135 bits a second at
        # 500 kbit/s, 1,850 pairs, for 3 s, each pair as the bus would
        # serialise it (a frame every 270 us, not bursts that a bus cannot
        # carry: a burst of HOLD forged frames or more between a genuine
        # frame and its PDU pushes the genuine one out, docs/secoc.md)
        drv = DB.get_message_by_name("DRIVER_Command")
        body = drv.encode({"DRIVER_Command_Crc": 0, "DRIVER_Command_Counter": 0, "ThrottlePedal": 100,
                           "ModeRequest": 4, "KeyOn": 1, "ManualMgSwitch": 0, "ManualSunBandForce": 8000,
                           "ManualRingBandForce": 8000, "BrakePedal": 0})
        t0 = time.monotonic()
        while time.monotonic() - t0 < 3.0:
            c = rng.randrange(15)
            data = protect(drv.dbc.attributes["E2EDataId"].value, c, body)
            attacker.send(frame(DRV, data))
            attacker.send(frame(DRV_AUTH, bytes([c, rng.randrange(256)]) + rng.randbytes(3) + bytes(3)))
            sent["flood"] += 1
            # the next pair 540 us on (at most the bus's rate: python's
            # sends in the emulated machine are slower than that)
            next_at = t0 + sent["flood"] * 540e-6
            while time.monotonic() < next_at:
                pass
        time.sleep(0.5)
        # every status since the attack began (ECU_Status every 100 ms: 8.5 s
        # of attacks are at least 85 of them, more in lockstep's faster time)
        modes_under_attack = list(watch.modes[attack_from:])
        ecu_out = stop(ecu)
        # 4. a power cycle: the ECU again from its records (no --keys: they
        # are kept), the next trip; the captured pairs replayed once more
        trip_before = re.search(r"cycle Some\(\((\d+), \d+\)\)", ecu_out)
        ecu2 = subprocess.Popen([str(HEV), "ecu", "--can", CHANNEL, "--storage", str(tmp_path / "nvm"), "--lockstep"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        wait_ready(ecu2)
        time.sleep(1.5)
        for a, p in watch.pairs:
            attacker.send(frame(ACT, a))
            attacker.send(frame(ACT_AUTH, p))
            sent["replayed"] += 1
            time.sleep(0.01)
        time.sleep(0.5)
        ecu2_out = stop(ecu2)
    finally:
        watch.close()
        attacker.shutdown()
        plant_out = stop(plant)
    # what the ECU printed as it ran (its stderr, passed on by conftest's thread)
    printed = capsys.readouterr().out
    print(sent, printed, plant_out, ecu_out, ecu2_out, sep="\n")
    assert watch.max_band_n < 100, f"the plant applied a band under attack: {watch.max_band_n} N"
    assert len(modes_under_attack) >= 85 and set(modes_under_attack) == {"SYNERGY"}, modes_under_attack
    # no genuine frame lost to the flood: no E2E or timeout DTC of the driver's;
    # and none of the plant's (the restarted ECU takes what came before the
    # plant's first tick at that tick's time, not at its clock's start)
    assert "U0455-82" not in printed and "U0155-87" not in printed and "U0100-87" not in printed, printed
    # the modes the plant applied: each ECU's start-up, then Synergy; none
    # that a forged or replayed command carried (the captured pairs include
    # STARTUP ones, the forgeries MANUAL)
    assert re.search(r" - > STARTUP > SYNERGY > STARTUP > SYNERGY\n", plant_out), plant_out
    # the ECU: every forged DRIVER_Command refused and counted, the DTC set
    m = re.search(r"DRIVER_Command (\d+) verified (\d+) refused (\d+) unpaired", ecu_out)
    assert m and int(m.group(2)) + int(m.group(3)) >= sent["flood"] * 0.98, (m and m.groups(), sent)
    assert "DTC U0455-83 DriverAuthentication set" in printed, printed
    # the plant: the forgeries and the replays refused (a replay or a
    # forgery whose frame another overtook counts as unpaired)
    m = re.search(r"ECU_ActuatorCommand (\d+) verified (\d+) refused (\d+) unpaired", plant_out)
    assert m, plant_out
    refused = int(m.group(2)) + int(m.group(3))
    assert refused >= 0.98 * (sent["forged"] + sent["replayed"]), (m.groups(), sent)
    # after the power cycle, the new trip
    trip_after = re.search(r"cycle Some\(\((\d+), \d+\)\)", ecu2_out)
    assert trip_before and trip_after and int(trip_after.group(1)) == int(trip_before.group(1)) + 1, (ecu_out, ecu2_out)


def test_udsoncan_on_the_kernels_isotp_provisions_hev_ecu_and_its_records_keep_the_keys(tmp_path):
    """The provisioning an end-of-line tool does, on vcan0: udsoncan over the
    kernel's ISO-TP socket unlocks `hev ecu` (started without keys) and runs
    RoutineControl 0x0202 with three keys. The ECU stores the record before
    it sends under the new trip: its ECU_FreshnessSync (trip 1) verifies
    with OpenSSL's CMAC under the ECU key. Started again from its records
    (no keys given), it is secured with the next trip. No key is printed."""
    import udsoncan
    from cryptography.hazmat.primitives.ciphers import algorithms
    from cryptography.hazmat.primitives.cmac import CMAC
    from test_diag import kernel_client

    sync_id = DB.get_message_by_name("ECU_FreshnessSync").frame_id
    keys = [os.urandom(16) for _ in range(3)]
    ecu = subprocess.Popen([str(HEV), "ecu", "--can", CHANNEL, "--storage", str(tmp_path / "nvm")],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_ready(ecu)
    watch = open_bus([sync_id])
    try:
        with kernel_client(timeout=5.0) as c:
            c.change_session(udsoncan.services.DiagnosticSessionControl.Session.extendedDiagnosticSession)
            c.unlock_security_access(1)
            r = c.start_routine(0x0202, data=b"".join(keys))
            assert r.service_data.routine_status_record == b"\x01\x00\x01", r
        end = time.monotonic() + 10
        while True:
            m = watch.recv(0.5)
            assert time.monotonic() < end, "no ECU_FreshnessSync after the provisioning"
            if m is not None and m.arbitration_id == sync_id:
                break
        d = bytes(m.data)
        trip, reset = int.from_bytes(d[0:2], "little"), int.from_bytes(d[2:5], "little")
        assert (trip, reset) == (1, 1), (trip, reset)
        fv = (trip << 48) | (reset << 28) | (reset & 3)
        cmac = CMAC(algorithms.AES(keys[1]))
        cmac.update(sync_id.to_bytes(2, "big") + d[:5] + fv.to_bytes(8, "big"))
        assert cmac.finalize()[:3] == d[5:8], "the sync is not authentic under the ECU key"
    finally:
        watch.shutdown()
        out = stop(ecu)
    assert "cycle Some((1, " in out, out
    again = subprocess.Popen([str(HEV), "ecu", "--can", CHANNEL, "--storage", str(tmp_path / "nvm")],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_ready(again)  # "ready" comes after the records are read: the trip is moved by then
    out2 = stop(again)
    assert "cycle Some((2, " in out2, out2
    assert not any(k.hex() in out + out2 for k in keys), "a key in the output"
