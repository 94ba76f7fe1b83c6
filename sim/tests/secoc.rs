//! SecOC on the rig's bus (#31): the ECU, the plant and the driver node
//! secured with a rig's keys, and an attacker on the same in-process bus
//! (its own port: a node without the keys) that forges, replays, floods
//! and jumps the freshness. Each attack is judged where it would act: the
//! plant's actuators (what it applies), the ECU's mode and inputs.
use embedded_can::nb::Can;
use embedded_can::{Frame, Id, StandardId};
use hev_ecu::Mode;
use hev_ecu::faults::{Dtc, status};
use hev_plant::{Actuators, VehicleParams};
use hev_protocol::Message;
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::*;
use hev_protocol::secured::{self, RigKeys};
use hev_sim::bus::{BusFrame, Port};
use hev_sim::closed_loop::Rig;
use hev_sim::driver_node::DriverInputs;
use hev_sim::scenario::Scenario;

const SEED: u64 = 0x5EC0C;

fn keys() -> RigKeys {
    RigKeys::derived(SEED)
}

/// A secured rig on the synergy run, and the attacker's port.
fn rig() -> (Rig, Scenario, Port) {
    let sc = Scenario::load("synergy").unwrap();
    let mut rig = Rig::new(&VehicleParams::paper(), sc.initial_soc_pct).unwrap();
    rig.secure(&keys()).unwrap();
    let attacker = rig.port();
    (rig, sc, attacker)
}

/// Runs to `until_ms`; every frame that crossed the bus, and the modes.
fn run_to(rig: &mut Rig, sc: &Scenario, until_ms: u64) -> (Vec<BusFrame>, Vec<Mode>) {
    let (mut frames, mut modes) = (Vec::new(), Vec::new());
    while rig.time_ms() < until_ms {
        let i = DriverInputs::from_scenario(sc, rig.time_ms() as f64 / 1000.0);
        frames.extend_from_slice(rig.tick(Some(&i)).unwrap());
        modes.push(rig.ecu.ecu.mode());
    }
    (frames, modes)
}

fn frame(id: u16, data: &[u8; 8]) -> BusFrame {
    BusFrame::new(Id::Standard(StandardId::new(id).unwrap()), data).unwrap()
}

fn id_of(f: &BusFrame) -> u16 {
    match f.id() {
        Id::Standard(s) => s.as_raw(),
        Id::Extended(_) => u16::MAX,
    }
}

/// The secured rig drives the paper's synergy run as the unsecured one:
/// the same modes once both are up, every secured frame followed by its
/// PDU, every PDU verified, nothing refused.
#[test]
fn a_secured_rig_runs_as_an_unsecured_one_with_every_frame_verified() {
    let (mut rig, sc, _) = rig();
    let (frames, modes) = run_to(&mut rig, &sc, 10_000);
    let sc2 = Scenario::load("synergy").unwrap();
    let mut plain = Rig::new(&VehicleParams::paper(), sc2.initial_soc_pct).unwrap();
    let (plain_frames, plain_modes) = run_to(&mut plain, &sc2, 10_000);
    assert_eq!(modes.last(), Some(&Mode::Synergy));
    // the same mode sequence (the secured one may start a tick later: the
    // plant's PLANT_Battery is secured from the ECU's first sync on)
    let dedup = |m: &[Mode]| {
        let mut v = m.to_vec();
        v.dedup();
        v
    };
    assert_eq!(dedup(&modes), dedup(&plain_modes));
    let (v_secured, v_plain) = (rig.plant.node.plant.vehicle_speed_mps(), plain.plant.node.plant.vehicle_speed_mps());
    assert!((v_secured - v_plain).abs() < 0.05, "{v_secured} against {v_plain} m/s at 10 s");
    let count = |fs: &[BusFrame], id: u16| fs.iter().filter(|f| id_of(f) == id).count();
    for s in secured::SECURED {
        let (a, c) = (count(&frames, s.authentic_id), count(&frames, s.crypto_id));
        assert!(a > 0 && a - c <= 1, "{:#x}: {a} frames, {c} PDUs", s.authentic_id);
        assert_eq!(count(&plain_frames, s.crypto_id), 0, "no PDU on an unsecured rig");
    }
    assert_eq!(count(&frames, secured::SYNC_ID), 10, "a sync a second");
    let ecu = rig.ecu.ecu.secoc_status();
    assert!(ecu.provisioned);
    assert_eq!((ecu.driver.failed, ecu.battery.failed), (0, 0));
    assert_eq!(ecu.driver.verified as usize, count(&frames, DriverCommandAuth::ID));
    assert_eq!(ecu.battery.verified as usize, count(&frames, PlantBatteryAuth::ID));
    let plant = rig.plant.node.secoc_stats().unwrap();
    assert_eq!(plant.syncs, 10);
    assert_eq!(plant.actuator_command.verified as usize, count(&frames, EcuActuatorCommandAuth::ID));
    assert_eq!((plant.actuator_command.failed, plant.mg_command.failed, plant.driver_command.failed), (0, 0, 0));
    // only the first tick's frames, sent before the ECU's first sync, went
    // without their PDU
    assert_eq!((rig.driver_node().unsecured_sent(), plant.unsecured_sent), (Some(1), 1));
    assert!(rig.ecu.ecu.faults().records.is_empty(), "{:?}", rig.ecu.ecu.faults().records);
}

/// An ECU_ActuatorCommand with a valid E2E CRC and the next counter (the
/// attacker knows the DBC's data ID and watched the counters), both bands
/// at full force, and a made-up PDU: the plant applies none of it, and the
/// mode it reports applying (`hev plant`'s modes) is the ECU's, not the
/// forgery's.
#[test]
fn a_forged_command_with_a_valid_e2e_crc_and_counter_moves_no_actuator() {
    let (mut rig, sc, mut attacker) = rig();
    let (frames, _) = run_to(&mut rig, &sc, 5_000);
    let last = frames.iter().rev().find(|f| id_of(f) == EcuActuatorCommand::ID).unwrap();
    let mut e2e = E2eSender::new();
    // the attacker's counter continues the ECU's
    let next = (last.data()[1] & 0x0F) as usize;
    for _ in 0..=next {
        let mut scratch = Message::from(EcuActuatorCommand::new());
        scratch.protect(&mut e2e);
    }
    let mut m = EcuActuatorCommand::new();
    m.set_sun_band_force_cmd_n_saturating(8000.0).set_ring_band_force_cmd_n_saturating(8000.0);
    m.set_engine_throttle_cmd_pct_saturating(100.0).set_cmd_active_mode(EcuActuatorCommandCmdActiveMode::Startup);
    let mut forged = Message::from(m);
    forged.protect(&mut e2e);
    assert!(EcuActuatorCommand::SPEC.e2e.is_some(), "E2E-protected");
    let failed_before = rig.plant.node.secoc_stats().unwrap().actuator_command.failed;
    // the forged frame and a PDU with its link and a made-up MAC, after the
    // ECU's own frames in the tick (the plant reads them last)
    for k in 0..50u32 {
        let link = forged.as_bytes()[1] & 0x0F;
        attacker.transmit(&frame(EcuActuatorCommand::ID, forged.as_bytes())).unwrap();
        let mac = k.wrapping_mul(0x9E37_79B9).to_le_bytes();
        attacker
            .transmit(&frame(EcuActuatorCommandAuth::ID, &[link, k as u8, mac[0], mac[1], mac[2], 0, 0, 0]))
            .unwrap();
        let i = DriverInputs::from_scenario(&sc, rig.time_ms() as f64 / 1000.0);
        rig.tick(Some(&i)).unwrap();
        let a: &Actuators = rig.plant.node.actuators();
        assert!(a.sun_band_force_n < 1.0 && a.ring_band_force_n < 1.0, "tick {k}: {a:?}");
        assert_eq!(rig.plant.node.applied_mode(), Some(EcuActuatorCommandCmdActiveMode::Synergy), "tick {k}");
    }
    let stats = rig.plant.node.secoc_stats().unwrap();
    assert_eq!(stats.actuator_command.failed - failed_before, 50, "every forgery refused, and counted");
    assert_eq!(rig.ecu.ecu.mode(), Mode::Synergy);
}

/// The last genuine ECU_ActuatorCommand and its PDU in `frames` whose
/// command differs from what the ECU commands at the end (so that a replay
/// that got through would show).
fn captured_pair(frames: &[BusFrame], id: u16, crypto_id: u16, keep: impl Fn(&[u8]) -> bool) -> (BusFrame, BusFrame) {
    let k = frames
        .windows(2)
        .rposition(|w| id_of(&w[0]) == id && id_of(&w[1]) == crypto_id && keep(w[0].data()))
        .expect("a pair to capture");
    (frames[k], frames[k + 1])
}

/// A captured genuine command replayed seconds later, and after the ECU's
/// power cycle: refused each time, and counted; the plant applies the
/// ECU's command of the moment, not the captured one.
#[test]
fn a_replayed_genuine_command_is_refused_seconds_later_and_after_a_power_cycle() {
    let (mut rig, sc, mut attacker) = rig();
    // the launch: the ECU commands the ring band (Charging) or throttle; by
    // 8 s it is in Synergy with both bands released
    let (frames, _) = run_to(&mut rig, &sc, 8_000);
    let (cmd, pdu) = captured_pair(&frames, EcuActuatorCommand::ID, EcuActuatorCommandAuth::ID, |d| {
        EcuActuatorCommand::from_bytes(d).unwrap().engine_throttle_cmd_pct() > 1.0
    });
    let captured = EcuActuatorCommand::from_bytes(cmd.data()).unwrap().engine_throttle_cmd_pct();
    let replay = |rig: &mut Rig, attacker: &mut Port, ticks: u32| {
        let failed = rig.plant.node.secoc_stats().unwrap().actuator_command.failed;
        for _ in 0..ticks {
            attacker.transmit(&cmd).unwrap();
            attacker.transmit(&pdu).unwrap();
            let i = DriverInputs::from_scenario(&sc, rig.time_ms() as f64 / 1000.0);
            // the ECU's own command of this tick: the tick's last one
            let genuine =
                rig.tick(Some(&i)).unwrap().iter().rev().find(|f| id_of(f) == EcuActuatorCommand::ID).copied();
            let genuine = EcuActuatorCommand::from_bytes(genuine.unwrap().data()).unwrap().engine_throttle_cmd_pct();
            let applied = rig.plant.node.actuators().throttle_pct as f32;
            assert_eq!(applied, genuine, "the ECU's throttle, not the captured {captured} %");
        }
        rig.plant.node.secoc_stats().unwrap().actuator_command.failed - failed
    };
    assert_eq!(replay(&mut rig, &mut attacker, 20), 20, "seconds later: refused");
    // the ECU power-cycles: a new trip, stored; the plant follows its sync
    let trip = rig.plant.node.secoc_cycle().unwrap().0;
    rig.reset_ecu();
    let until = rig.time_ms() + 2_000;
    run_to(&mut rig, &sc, until);
    assert_eq!(rig.plant.node.secoc_cycle().unwrap().0, trip + 1, "the new trip");
    assert_eq!(replay(&mut rig, &mut attacker, 20), 20, "after the power cycle: refused");
    // the whole car power-cycles: the ECU from its records (the next trip),
    // the plant resumed from the cycle its records kept, its receivers
    // empty. Before the ECU's first sync, the attacker replays the last
    // cycle's sync and a pair of frames of that cycle: both refused.
    let until = rig.time_ms() + 1_500;
    let (frames, _) = run_to(&mut rig, &sc, until);
    // the last sync and the first command of its cycle (message counter 0:
    // a receiver that forgot everything would rebuild its value at once)
    let at = frames.iter().rposition(|f| id_of(f) == secured::SYNC_ID).unwrap();
    let old_sync = frames[at];
    let (cmd, pdu) = captured_pair(&frames[at..at + 8], EcuActuatorCommand::ID, EcuActuatorCommandAuth::ID, |_| true);
    let kept = rig.plant.node.secoc_cycle().unwrap();
    rig.reset_ecu();
    rig.plant.node.secure(&keys(), Some(kept));
    let before = rig.plant.node.secoc_stats().unwrap();
    for f in [old_sync, cmd, pdu] {
        attacker.transmit(&f).unwrap();
    }
    let i = DriverInputs::from_scenario(&sc, rig.time_ms() as f64 / 1000.0);
    rig.tick(Some(&i)).unwrap();
    let after = rig.plant.node.secoc_stats().unwrap();
    assert_eq!(after.syncs_refused - before.syncs_refused, 1, "the old sync");
    assert_eq!(after.syncs - before.syncs, 1, "the ECU's new one");
    assert_eq!(rig.plant.node.secoc_cycle().unwrap(), (kept.0 + 1, 1));
    assert_eq!(after.actuator_command.verified, 1, "the ECU's own command of this tick only");
}

/// SplitMix64, for the attacker's random bytes.
fn next(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Forged pairs a 10 ms tick at the whole bus's rate: 500 kbit/s carries
/// 37 frames of 135 bits (worst-case stuffing) in 10 ms.
const FLOOD_PAIRS_PER_TICK: u32 = 18;

/// A random-MAC flood of DRIVER_Commands (throttle 100 %, MANUAL with both
/// bands: valid E2E, random freshness and MAC) at the bus's rate for 10 s:
/// every one refused, the DTC set once, the ECU's control exactly as
/// without the flood, and the DTC healed a window after it.
#[test]
fn a_random_mac_flood_is_refused_sets_the_dtc_once_and_changes_no_control() {
    let (mut rig, sc, mut attacker) = rig();
    let (mut quiet, _, _) = rig_quiet();
    run_to(&mut rig, &sc, 5_000);
    run_to(&mut quiet, &sc, 5_000);
    let mut m = DriverCommand::new();
    m.set_throttle_pedal_pct_saturating(100.0)
        .set_mode_request(DriverCommandModeRequest::Manual)
        .set_manual_sun_band_force_n_saturating(8000.0)
        .set_manual_ring_band_force_n_saturating(8000.0);
    let mut e2e = E2eSender::new();
    let (mut state, mut sent) = (SEED, 0u32);
    let before = rig.ecu.ecu.secoc_status().driver;
    while rig.time_ms() < 15_000 {
        for _ in 0..FLOOD_PAIRS_PER_TICK {
            let mut forged = Message::from(m);
            forged.protect(&mut e2e);
            let r = next(&mut state).to_le_bytes();
            let link = forged.as_bytes()[1] & 0x0F;
            attacker.transmit(&frame(DriverCommand::ID, forged.as_bytes())).unwrap();
            attacker.transmit(&frame(DriverCommandAuth::ID, &[link, r[0], r[1], r[2], r[3], 0, 0, 0])).unwrap();
            sent += 1;
        }
        let i = DriverInputs::from_scenario(&sc, rig.time_ms() as f64 / 1000.0);
        rig.tick(Some(&i)).unwrap();
        quiet.tick(Some(&i)).unwrap();
        assert_eq!(rig.ecu.ecu.mode(), quiet.ecu.ecu.mode(), "at {} ms", rig.time_ms());
        assert_eq!(rig.ecu.ecu.command(), quiet.ecu.ecu.command(), "at {} ms", rig.time_ms());
    }
    let d = rig.ecu.ecu.secoc_status().driver;
    let genuine = quiet.ecu.ecu.secoc_status().driver.verified - before.verified;
    assert_eq!(d.verified - before.verified, genuine, "no forgery accepted, no genuine frame lost");
    assert_eq!(d.failed - before.failed, sent, "every forgery refused");
    assert_eq!(sent, 18_000);
    assert_eq!(rig.ecu.ecu.mode(), Mode::Synergy);
    assert_eq!(rig.plant.node.plant.vehicle_speed_mps(), quiet.plant.node.plant.vehicle_speed_mps(), "the same car");
    let rec = rig.ecu.ecu.faults().records.iter().find(|r| r.dtc == Dtc::DriverAuthentication).copied();
    let rec = rec.expect("the DTC");
    assert!(rec.active() && rec.status & status::CONFIRMED != 0);
    assert_eq!(rec.occurrences, 1, "set once, not once a frame");
    assert!(rec.freeze.time_ms >= 5_000 && rec.freeze.time_ms < 5_100, "within the threshold's first frames");
    // half a window after the flood's last frame: still failing; a whole
    // window after it: healed (testFailed off, confirmed kept)
    run_to(&mut rig, &sc, 15_500);
    let rec = rig.ecu.ecu.faults().records.iter().find(|r| r.dtc == Dtc::DriverAuthentication).copied().unwrap();
    assert!(rec.active(), "0.5 s after the last forgery");
    run_to(&mut rig, &sc, 16_100);
    let rec = rig.ecu.ecu.faults().records.iter().find(|r| r.dtc == Dtc::DriverAuthentication).copied().unwrap();
    assert!(!rec.active() && rec.status & status::CONFIRMED != 0, "{:#04x}", rec.status);
}

/// The same secured rig, with no attacker.
fn rig_quiet() -> (Rig, Scenario, Port) {
    rig()
}

/// A freshness jump beyond the window: a plant that heard nothing for 3 s
/// (the syncs of 2, 3, 4 and 5 s and 301 commands lost: its reset cycle
/// four behind, the reset flag naming another) refuses the ECU's frames
/// until the next sync, then verifies every one again.
#[test]
fn a_freshness_jump_beyond_the_window_is_recovered_by_the_next_sync() {
    let (mut rig, sc, _) = rig();
    let mut stamped = Vec::new();
    while rig.time_ms() < 8_000 {
        let t = rig.time_ms();
        let i = DriverInputs::from_scenario(&sc, t as f64 / 1000.0);
        stamped.extend(rig.tick(Some(&i)).unwrap().iter().map(|f| (t, *f)));
    }
    let mut plant = hev_sim::plant_node::PlantNode::new(VehicleParams::paper(), sc.initial_soc_pct);
    plant.secure(&keys(), None);
    let cmd_stats = |p: &hev_sim::plant_node::PlantNode| p.secoc_stats().unwrap().actuator_command;
    let feed = |p: &mut hev_sim::plant_node::PlantNode, from: u64, to: u64| {
        for (t, f) in stamped.iter().filter(|(t, _)| (from..to).contains(t)) {
            p.receive(*t, id_of(f), f.data());
        }
    };
    feed(&mut plant, 0, 2_000);
    let heard = cmd_stats(&plant);
    assert!(heard.verified >= 199 && heard.failed == 0, "{heard:?}");
    assert_eq!(plant.secoc_cycle().map(|c| c.1), Some(2), "the syncs at 0 and 1 s");
    // 2..5.01 s lost (the sync at 5 s among them); the ECU is in reset
    // cycle 6, the plant in 2, whose reset flag 6 shares
    feed(&mut plant, 5_010, 6_000);
    let jumped = cmd_stats(&plant);
    assert_eq!(jumped.verified, heard.verified, "nothing verified before the sync");
    assert_eq!(jumped.failed - heard.failed, 99, "every command of the cycle refused");
    feed(&mut plant, 6_000, 8_000);
    let after = cmd_stats(&plant);
    assert_eq!(plant.secoc_cycle().map(|c| c.1), Some(8));
    assert_eq!((after.verified - jumped.verified, after.failed - jumped.failed), (200, 0), "all verified again");
}

/// The reset counter's rollover: the master at the counter's end starts
/// the next trip from reset 1 and stores it; the plant and the driver node
/// follow, and nothing is refused across it.
#[test]
fn a_reset_counter_rollover_starts_a_new_trip_and_nothing_is_refused() {
    use hev_ecu::secure::{SECOC_RECORD_VERSION, SecOcRecord};
    use hev_ecu::storage::{Block, load};
    let (mut rig, sc, _) = rig();
    run_to(&mut rig, &sc, 3_000);
    let (trip, _) = rig.ecu.ecu.secoc_status().cycle.unwrap();
    rig.ecu.ecu.secoc_set_cycle(trip, hev_protocol::secoc::RESET_MAX - 1);
    // the jump itself (a test's shortcut, not a counter's step) costs the
    // frames of the one tick sent before the slaves took its sync
    run_to(&mut rig, &sc, 3_500);
    let refused = |rig: &Rig| {
        let (ecu, plant) = (rig.ecu.ecu.secoc_status(), rig.plant.node.secoc_stats().unwrap());
        [
            ecu.driver.failed,
            ecu.battery.failed,
            plant.actuator_command.failed,
            plant.mg_command.failed,
            plant.syncs_refused,
        ]
    };
    let at_jump = refused(&rig);
    assert!(at_jump.iter().all(|n| *n <= 1), "{at_jump:?}");
    let (_, modes) = run_to(&mut rig, &sc, 6_000);
    // syncs at 3.01 s (RESET_MAX - 1), 4.01 s (RESET_MAX), 5.01 s (the next trip, 1)
    assert_eq!(rig.ecu.ecu.secoc_status().cycle, Some((trip + 1, 1)));
    assert_eq!(rig.plant.node.secoc_cycle(), Some((trip + 1, 1)));
    let stored: SecOcRecord = load(&mut rig.storage, Block::SecOc, SECOC_RECORD_VERSION).unwrap();
    assert_eq!(stored.trip, trip + 1, "the new trip stored");
    assert_eq!(refused(&rig), at_jump, "nothing refused across the rollover");
    assert!(modes.iter().all(|m| *m == Mode::Synergy), "control unmoved");
    // the power cycle after it: the trip after the stored one
    rig.reset_ecu();
    assert_eq!(rig.ecu.ecu.secoc_status().cycle, Some((trip + 2, 1)));
}

/// The trip's end: the next trip is stored a reset cycle ahead of the sync
/// that starts it, so that sync goes out on time; a store that fails
/// holds that sync (and everything under the new trip) back until a store
/// succeeds, while the frames of the old trip go on.
#[test]
fn the_next_trip_is_stored_ahead_of_its_sync_and_a_failed_store_holds_that_sync_back() {
    use hev_ecu::Ecu;
    use hev_ecu::secure::{SECOC_RECORD_VERSION, SecOcRecord};
    use hev_ecu::storage::{Block, RamStorage, store};
    use hev_protocol::secoc::RESET_MAX;
    let mut s = RamStorage::default();
    store(&mut s, Block::SecOc, SECOC_RECORD_VERSION, &SecOcRecord::new(&keys(), 7)).unwrap();
    let mut ecu = Ecu::from_storage(&mut s, 0);
    ecu.secoc_set_cycle(8, RESET_MAX);
    let syncs = |out: &[Message]| {
        out.iter()
            .filter(|m| m.id() == EcuFreshnessSync::ID)
            .map(|m| EcuFreshnessSync::from_bytes(m.as_bytes()).unwrap())
            .map(|s| (s.trip_counter(), s.reset_counter()))
            .collect::<Vec<_>>()
    };
    // the last reset cycle of trip 8: its sync, and trip 9 to be stored now
    assert_eq!(syncs(&ecu.step(0)), [(8, RESET_MAX)]);
    assert_eq!(ecu.secoc_record().map(|r| r.trip), Some(9));
    assert!(ecu.take_secoc_dirty(), "trip 9 to store a cycle ahead");
    ecu.secoc_store_failed();
    // the store failed: at 1 s no sync of trip 9; trip 8's PDUs go on
    for t in (10..=1_500).step_by(10) {
        let out = ecu.step(t);
        assert_eq!(syncs(&out), [], "{t} ms: a sync under a trip not stored");
        assert!(out.iter().any(|m| m.id() == EcuActuatorCommandAuth::ID), "{t} ms: the old trip's PDU");
    }
    assert_eq!(ecu.secoc_status().cycle, Some((8, RESET_MAX)));
    // stored at last: trip 9's sync at the next step
    assert!(ecu.take_secoc_dirty());
    assert_eq!(syncs(&ecu.step(1_510)), [(9, 1)]);
    // stored on time, the same end is seamless: trip 10 stored at the
    // last cycle's sync, its own sync a cycle later
    ecu.secoc_set_cycle(9, RESET_MAX);
    assert_eq!(syncs(&ecu.step(1_520)), [(9, RESET_MAX)]);
    assert!(ecu.take_secoc_dirty());
    let later: Vec<_> = (1_530..=2_520).step_by(10).flat_map(|t| syncs(&ecu.step(t))).collect();
    assert_eq!(later, [(10, 1)]);
}
