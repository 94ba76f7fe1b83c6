"""python-can plays the plant and the driver; the ECU firmware (`hev ecu`)
runs on vcan0. Checked with cantools: Table 1 commands, E2E rejection,
timeouts, bus abuse."""
import time

import can


def mode(d):
    return str(d["CmdActiveMode"])


def test_table_1_commands_for_each_input(restbus):
    r = restbus
    r.values.update(ThrottlePedal=5.0, VehicleSpeed=0.0, BatterySoc=50.0)
    d = r.wait_for(lambda d: mode(d) == "CHARGING" and d["RingBandForceCmd"] == 3000)
    assert d["SunBandForceCmd"] == 0 and str(d["MgSwitchCmd"]) == "FORWARD"
    assert abs(d["EngineThrottleCmd"] - 5.0) < 0.05
    r.values.update(ThrottlePedal=30.0, BatterySoc=20.0)
    d = r.wait_for(lambda d: mode(d) == "ICE_ONLY" and d["SunBandForceCmd"] == 2000)
    assert d["RingBandForceCmd"] == 0 and str(d["MgSwitchCmd"]) == "GROUNDED"
    # AUTO spends a surplus of charge in Synergy at speed (SOC above 55 + 2 %, from 60 km/h)
    r.values.update(BatterySoc=65.0, VehicleSpeed=80.0)
    d = r.wait_for(lambda d: mode(d) == "SYNERGY" and d["SunBandForceCmd"] == 0)
    assert d["RingBandForceCmd"] == 0 and str(d["MgSwitchCmd"]) == "REVERSE"
    # never both bands, in any frame seen
    for _, n, x in r.rx:
        if n == "ECU_ActuatorCommand":
            assert not (x["SunBandForceCmd"] > 64 and x["RingBandForceCmd"] > 64), x


def test_bad_crc_is_rejected_and_leads_to_the_safe_state(restbus):
    r = restbus
    r.values.update(ThrottlePedal=30.0, BatterySoc=65.0, VehicleSpeed=80.0)
    r.wait_for(lambda d: mode(d) == "SYNERGY")
    r.corrupt.add("PLANT_Engine")
    d = r.wait_for(lambda d: mode(d) == "SAFE", timeout=1.0)
    assert str(d["MgSwitchCmd"]) == "GROUNDED" and d["EngineThrottleCmd"] == 0
    st = r.wait_for(lambda s: s["FaultPlantE2e"] == 1, name="ECU_Status", timeout=1.0)
    assert st["MilOn"] == 1 and st["DtcCount"] >= 1
    r.corrupt.clear()
    r.wait_for(lambda d: mode(d) == "SYNERGY", timeout=3.0)


def test_wrong_counters_are_rejected(restbus, bus):
    r = restbus
    r.values.update(ThrottlePedal=30.0, BatterySoc=65.0, VehicleSpeed=80.0)
    r.wait_for(lambda d: mode(d) == "SYNERGY")
    # a replayed driver frame: valid CRC, stale counter
    import p11  # noqa: PLC0415

    m = can.Message(arbitration_id=0x100, is_extended_id=False, data=p11.protect(4352, 3, bytes(8)))
    r.driver_on = False
    for _ in range(20):
        bus.send(m)
        time.sleep(0.01)
    d = r.wait_for(lambda d: mode(d) == "SAFE", timeout=1.0)
    assert d["EngineThrottleCmd"] == 0


def test_plant_timeout_leads_to_the_safe_state_within_100_ms(restbus):
    r = restbus
    r.values.update(ThrottlePedal=5.0)
    r.wait_for(lambda d: mode(d) == "CHARGING")
    r.plant_on = False
    t_stop = time.time()  # the clock of the kernel's stamps in r.rx
    r.wait_for(lambda d: mode(d) == "SAFE", timeout=1.0)
    with r.lock:
        t_safe = next(t for t, n, d in r.rx if n == "ECU_ActuatorCommand" and t > t_stop and mode(d) == "SAFE")
    assert t_safe - t_stop < 0.1, f"safe after {1000 * (t_safe - t_stop):.0f} ms"
    st = r.wait_for(lambda s: s["FaultPlantTimeout"] == 1, name="ECU_Status", timeout=1.0)
    assert st["ActiveMode"] == "SAFE"
    r.plant_on = True
    r.wait_for(lambda d: mode(d) == "CHARGING", timeout=3.0)


def test_a_wrong_dlc_gives_the_safe_state_within_100_ms(restbus, bus):
    # (The floods are in test_floods.py, in lockstep: in real time beside a
    # loaded host the python restbus here, which plays the plant, is starved
    # by the flood generator past the ECU's 30 ms timeout, and the check
    # would judge the host, not the ECU.)
    r = restbus
    r.values.update(ThrottlePedal=30.0, BatterySoc=20.0)
    r.wait_for(lambda d: mode(d) == "ICE_ONLY")
    t_bad = time.time()  # the clock of the kernel's stamps in r.rx
    bus.send(can.Message(arbitration_id=0x302, is_extended_id=False, data=bytes(5)))
    r.wait_for(lambda d: mode(d) == "SAFE", timeout=1.0)
    with r.lock:
        t_safe = next(t for t, n, d in r.rx if n == "ECU_ActuatorCommand" and t > t_bad and mode(d) == "SAFE")
    assert t_safe - t_bad < 0.1, f"safe {1000 * (t_safe - t_bad):.0f} ms after a wrong DLC"
    r.wait_for(lambda d: mode(d) == "ICE_ONLY", timeout=3.0)
