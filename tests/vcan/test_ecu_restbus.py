"""python-can plays the plant and the driver; the ECU firmware (`hev ecu`)
runs on vcan0. Checked with cantools: Table 1 commands, E2E rejection,
timeouts, bus abuse.

What the ECU decides is checked in lockstep (`lockstep_restbus`: its clock
is the restbus's ticks, timeouts in simulated seconds, and a loaded machine
cannot starve the sender past the ECU's timeouts); how fast it reacts on
the wall clock, in real time (`restbus`), where a stalled machine spoils an
attempt instead of failing it (`reaction_ms`)."""
import time

import can
from restbus import check_plant_timeout, mode


def test_table_1_commands_for_each_input(lockstep_restbus):
    r = lockstep_restbus
    r.values.update(ThrottlePedal=5.0, VehicleSpeed=0.0, BatterySoc=50.0)
    d = r.wait_for(lambda d: mode(d) == "CHARGING" and d["RingBandForceCmd"] == 3000, timeout=1.0)
    assert d["SunBandForceCmd"] == 0 and str(d["MgSwitchCmd"]) == "FORWARD"
    assert abs(d["EngineThrottleCmd"] - 5.0) < 0.05
    r.values.update(ThrottlePedal=30.0, BatterySoc=20.0)
    d = r.wait_for(lambda d: mode(d) == "ICE_ONLY" and d["SunBandForceCmd"] == 2000, timeout=1.5)
    assert d["RingBandForceCmd"] == 0 and str(d["MgSwitchCmd"]) == "GROUNDED"
    # AUTO spends a surplus of charge in Synergy at speed (SOC above 55 + 2 %, from 60 km/h)
    r.values.update(BatterySoc=65.0, VehicleSpeed=80.0)
    d = r.wait_for(lambda d: mode(d) == "SYNERGY" and d["SunBandForceCmd"] == 0, timeout=1.0)
    assert d["RingBandForceCmd"] == 0 and str(d["MgSwitchCmd"]) == "REVERSE"
    # never both bands, in any frame seen
    for _, n, x in r.rx:
        if n == "ECU_ActuatorCommand":
            assert not (x["SunBandForceCmd"] > 64 and x["RingBandForceCmd"] > 64), x


def test_bad_crc_is_rejected_and_leads_to_the_safe_state(lockstep_restbus):
    r = lockstep_restbus
    r.values.update(ThrottlePedal=30.0, BatterySoc=65.0, VehicleSpeed=80.0)
    r.wait_for(lambda d: mode(d) == "SYNERGY", timeout=1.5)
    r.corrupt.add("PLANT_Engine")
    # the first bad frame, at the next step: well before any timeout (40 ms)
    d = r.wait_for(lambda d: mode(d) == "SAFE", timeout=0.03)
    assert str(d["MgSwitchCmd"]) == "GROUNDED" and d["EngineThrottleCmd"] == 0
    st = r.wait_for(lambda s: s["FaultPlantE2e"] == 1, name="ECU_Status", timeout=0.2)
    assert st["MilOn"] == 1 and st["DtcCount"] >= 1
    r.corrupt.clear()
    # the recovery debounce (200 ms), then Synergy again
    r.wait_for(lambda d: mode(d) == "SYNERGY", timeout=1.0)


def test_wrong_counters_are_rejected(lockstep_restbus, bus):
    r = lockstep_restbus
    r.values.update(ThrottlePedal=30.0, BatterySoc=65.0, VehicleSpeed=80.0)
    r.wait_for(lambda d: mode(d) == "SYNERGY", timeout=1.5)
    # a replayed driver frame: valid CRC, stale counter. It comes every
    # tick, twice the driver's 20 ms cycle, in place of the driver's own:
    # accepted, it would keep the driver's input from timing out (60 ms).
    import p11  # noqa: PLC0415

    m = can.Message(arbitration_id=0x100, is_extended_id=False, data=p11.protect(4352, 3, bytes(8)))
    r.driver_on = False
    for _ in range(3):
        bus.send(m)
        r.wait_ticks(1)
    # rejected as a driver E2E fault (not a timeout, which needs 60 ms)
    r.wait_for(lambda s: s["FaultDriverE2e"] == 1, name="ECU_Status", timeout=0.2)
    d = r.last()
    assert mode(d) == "SAFE" and d["EngineThrottleCmd"] == 0, d


ATTEMPTS = 8


INPUT_FAULTS = ("FaultDriverTimeout", "FaultDriverE2e", "FaultPlantTimeout", "FaultPlantE2e")


def safe_for(r, t_safe, cause):
    """None when the first ECU_Status after `t_safe` says SAFE for `cause`
    alone; else why the attempt is spoiled (a timeout of the ECU's own
    stall as well, or no status in time). SAFE without its cause fails."""
    try:
        _, st = r.first_after(t_safe, lambda s: True, timeout=1.0, name="ECU_Status")
    except AssertionError:
        return "no ECU_Status within 1 s of SAFE"
    if st["ActiveMode"] != "SAFE":
        return f"the ECU_Status after SAFE came late, in {st['ActiveMode']}"
    others = [f for f in INPUT_FAULTS if f != cause and st[f] == 1]
    if others:
        return f"SAFE with {', '.join(others)} as well: a stall's own timeout"
    assert st[cause] == 1, f"SAFE without {cause}: {st}"
    return None


def reaction_ms(r, settle, act, held, cause):
    """From an event to the first SAFE command after it, in ms of the kernel's
    stamps. `settle` brings the ECU to the mode `held`; `act(watch)` causes
    the event and returns its time (`watch`: the restbus's own frames, seen
    from 50 ms before it on); `cause` is the ECU_Status flag the event sets.

    The ECU sends a command every 10 ms. When the (emulated, loaded) machine
    stalls as a whole, every process stops, and there is no reaction left to
    time. An attempt is spoiled, reported and made again (up to ATTEMPTS
    times), when the ECU did not settle in `held` within 3 s or had left it
    before the event (a stall of the restbus past the ECU's timeouts), when
    no command at all came in the second after the event, or when its
    commands show a stall (a gap over 25 ms) or the restbus's frames went
    out over 15 ms late (`tx_late_ms`: the kernel sends them, so only a
    stall of the whole machine makes them late) in the window being timed
    (a restbus stalled past the ECU's timeouts would give SAFE for a cause
    of its own, which is not the reaction), or when the status after SAFE
    shows an input fault besides `cause`. An ECU that goes on commanding
    `held` for a second after the event fails at once. The bound itself is
    never relaxed; what the ECU decides, and in how much of its own time, is
    checked in lockstep, where no stall can spoil it
    (`test_..._in_lockstep`)."""
    spoiled = []
    for _ in range(ATTEMPTS):
        settle()
        try:
            r.wait_for(lambda d: mode(d) == held, timeout=3.0)
        except AssertionError as e:
            spoiled.append(f"the ECU never settled in {held}: {e}")
            print(f"attempt spoiled: {spoiled[-1]}")
            continue
        with r.watch() as w:
            # the watch spans the 30 ms before the event (a plant's silence
            # begins up to a cycle before its tasks stop): 50 ms and more
            r.wait_ticks(6)
            t_event = act(w)
            timed = _one_attempt(r, w, t_event, held, cause)
        if isinstance(timed, float):
            return timed
        spoiled.append(timed)
        print(f"attempt spoiled: {timed}")
    raise AssertionError(f"{ATTEMPTS} attempts spoiled by stalls: {spoiled}")


def _one_attempt(r, w, t_event, held, cause):
    """After the event of an attempt of `reaction_ms`: the reaction in ms,
    or why the attempt is spoiled; raises if the ECU failed it."""
    try:
        t_safe, _ = r.first_after(t_event, lambda d: mode(d) == "SAFE", timeout=1.0)
    except AssertionError:
        before = r.last_before(t_event)
        with r.lock:
            after = sum(1 for t, n, _ in r.rx if n == "ECU_ActuatorCommand" and t > t_event)
        if before is not None and mode(before) == held and after:
            raise  # the ECU ran on after the event and did not go to SAFE: its failure
        # the ECU (or this receiver) silent for a second: the machine stalled
        return (f"no SAFE within 1 s: the ECU {mode(before) if before else 'silent'} before "
                f"the event, {after} commands after it")
    before = r.last_before(t_event)
    with r.lock:
        stamps = [t for t, n, _ in r.rx if n == "ECU_ActuatorCommand" and t_event - 0.03 <= t <= t_safe]
    gap_ms = max((1000 * (b - a) for a, b in zip(stamps, stamps[1:])), default=0.0)
    # a restbus stalled past the ECU's timeouts gives SAFE for its own cause
    tx_late_ms = r.tx_late_ms(t_event - 0.03, t_safe, w)
    if before is None or mode(before) != held:
        return f"the ECU was {mode(before) if before else 'silent'} before the event"
    if gap_ms > 25:
        return f"the machine stalled {gap_ms:.0f} ms while the reaction was timed"
    if tx_late_ms > 15:
        return f"the restbus's frames went out {tx_late_ms:.0f} ms late while the reaction was timed"
    why = safe_for(r, t_safe, cause)
    if why is None:
        return 1000 * (t_safe - t_event)
    return why


def test_plant_timeout_leads_to_the_safe_state_within_100_ms(restbus):
    r = restbus

    def settle():
        r.plant_on = True
        r.values.update(ThrottlePedal=5.0)

    def stop_the_plant(watch):
        r.plant_on = False
        # the kernel's stamp of the plant's oldest last 10 ms frame
        return r.plant_silent_since(watch)

    ms = reaction_ms(r, settle, stop_the_plant, "CHARGING", "FaultPlantTimeout")
    print(f"SAFE {ms:.1f} ms after the plant's last frame")
    # 30 ms of timeout plus one 10 ms task: 100 ms is the requirement's bound
    assert ms < 100, f"safe {ms:.0f} ms after the last plant frame"
    st = r.wait_for(lambda s: s["FaultPlantTimeout"] == 1, name="ECU_Status", timeout=1.0)
    assert st["ActiveMode"] == "SAFE"
    # (the way back is checked in lockstep, below: in real time it would
    # judge the loaded machine's restbus again)


def test_plant_timeout_gives_the_safe_state_and_the_way_back_in_lockstep(lockstep_restbus):
    check_plant_timeout(lockstep_restbus)


def test_a_wrong_dlc_gives_the_safe_state_within_100_ms(restbus, bus):
    # (The floods are in test_floods.py, in lockstep: in real time beside a
    # loaded host the python restbus here, which plays the plant, is starved
    # by the flood generator past the ECU's 30 ms timeout, and the check
    # would judge the host, not the ECU.)
    r = restbus

    def settle():
        r.values.update(ThrottlePedal=30.0, BatterySoc=20.0)

    def send_a_wrong_dlc(_watch):
        t_bad = time.time()  # the clock of the kernel's stamps in r.rx
        bus.send(can.Message(arbitration_id=0x302, is_extended_id=False, data=bytes(5)))
        return t_bad

    ms = reaction_ms(r, settle, send_a_wrong_dlc, "ICE_ONLY", "FaultPlantE2e")
    print(f"SAFE {ms:.1f} ms after a wrong DLC")
    assert ms < 100, f"safe {ms:.0f} ms after a wrong DLC"
