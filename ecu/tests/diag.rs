//! The ECU's diagnostics through its own entry points (`diag_receive`,
//! `diag_poll`): UDS requests in ISO-TP frames on 0x7E0/0x7DF, the
//! responses on 0x7E8, the DIDs of `dbc/diagnostics.toml`, the records a
//! write leaves. The peers (udsoncan, can-isotp, the kernel's ISO-TP) are
//! in tests/vcan/test_diag.py.
use hev_ecu::diag::{self, DIDS, DidGroup, DidSpec, DidType, did};
use hev_ecu::driver::{Clock, EcuDriver};
use hev_ecu::isotp::{Config, Indication, IsoTp};
use hev_ecu::storage::{Block, RamStorage};
use hev_ecu::uds::{Reset, Session};
use hev_ecu::{Calibration, Ecu, faults::FaultMemory};

mod common;
use common::Bench;

/// A tester: its own ISO-TP connection (the ECU's responses in, its
/// requests out) against the ECU's entry points, on a simulated clock.
struct Tester {
    ecu: Ecu,
    tp: IsoTp<4095>,
    now_us: u64,
    /// Frames the ECU sent, with their times.
    sent: Vec<(u64, [u8; 8])>,
}

impl Tester {
    fn new(ecu: Ecu, cfg: Config) -> Self {
        Tester { ecu, tp: IsoTp::new(cfg), now_us: 1_000_000, sent: Vec::new() }
    }

    /// Sends `req` physically and runs both sides until the response has
    /// come (or `limit_us` has passed); the response, if any.
    fn request(&mut self, req: &[u8]) -> Option<Vec<u8>> {
        self.request_on(diag::REQUEST_ID, req, 2_000_000)
    }

    fn request_on(&mut self, id: u16, req: &[u8], limit_us: u64) -> Option<Vec<u8>> {
        self.tp.send(req).unwrap();
        let end = self.now_us + limit_us;
        while self.now_us < end {
            while let Some(f) = self.tp.poll(self.now_us) {
                self.ecu.diag_receive(self.now_us, id, &f);
            }
            while let Some(f) = self.ecu.diag_poll(self.now_us) {
                self.sent.push((self.now_us, f));
                if let Some(Indication::Message) = self.tp.on_frame(self.now_us, &f, false) {
                    return Some(self.tp.message().to_vec());
                }
            }
            self.now_us += 100;
        }
        None
    }
}

fn tester() -> Tester {
    Tester::new(Ecu::new(Calibration::default(), FaultMemory::default()), Config::default())
}

#[test]
fn the_table_is_the_files_and_consistent() {
    // ISO 14229-1, Table C.1's identifiers where the file names them
    assert_eq!(did::VIN, 0xF190);
    assert_eq!(did::SOFTWARE_VERSION, 0xF195);
    assert_eq!(did::ECU_SERIAL_NUMBER, 0xF18C);
    for d in DIDS {
        let len = match d.ty {
            DidType::U8 => 1,
            DidType::U16 => 2,
            DidType::U32 | DidType::F32 => 4,
            DidType::Ascii | DidType::Bytes => d.len,
        };
        assert_eq!(d.len, len, "{}", d.name);
        assert_eq!(DidSpec::by_name(d.name).map(|s| s.id), Some(d.id));
        assert!(d.group != DidGroup::Calibration || d.writable, "{}: a calibration field is writable", d.name);
    }
    // every calibration field (the generated code also refuses to compile otherwise)
    assert_eq!(DIDS.iter().filter(|d| d.group == DidGroup::Calibration).count(), 48);
}

#[test]
fn every_did_reads_its_length_and_the_calibration_its_value() {
    let mut t = tester();
    for d in DIDS {
        let r = t.request(&[0x22, (d.id >> 8) as u8, d.id as u8]).unwrap();
        assert_eq!(r.get(..3), Some(&[0x62, (d.id >> 8) as u8, d.id as u8][..]), "{}", d.name);
        assert_eq!(r.len() - 3, d.len as usize, "{}: ISO 14229-1 11.2.3: the record as long as the DID's", d.name);
    }
    let r = t.request(&[0x22, 0x02, 0x1E]).unwrap();
    assert_eq!(f32::from_be_bytes(r[3..7].try_into().unwrap()), Calibration::default().charge_current_a);
    let r = t.request(&[0x22, 0x02, 0x00]).unwrap();
    assert_eq!(u16::from_be_bytes([r[3], r[4]]), Calibration::default().task_period_ms);
}

#[test]
fn several_dids_in_one_request_and_an_unknown_one_left_out() {
    let mut t = tester();
    // 11.2.4: the unsupported 0x1234 is left out of the response
    let r = t.request(&[0x22, 0xF1, 0x90, 0x12, 0x34, 0x01, 0x00]).unwrap();
    assert_eq!(r.len(), 1 + 2 + 17 + 2 + 1);
    assert_eq!(&r[..3], &[0x62, 0xF1, 0x90]);
    assert_eq!(&r[20..22], &[0x01, 0x00]);
    // Table 7: none supported → 0x31
    assert_eq!(t.request(&[0x22, 0x12, 0x34]).unwrap(), vec![0x7F, 0x22, 0x31]);
}

#[test]
fn a_vin_written_in_the_extended_session_is_kept_across_a_reset() {
    let mut t = tester();
    let vin = b"WHEV0000000000042";
    let mut write = vec![0x2E, 0xF1, 0x90];
    write.extend_from_slice(vin);
    // 11.7: not in the default session (0x7F), then in the extended one
    assert_eq!(t.request(&write).unwrap(), vec![0x7F, 0x2E, 0x7F]);
    assert_eq!(t.request(&[0x10, 0x03]).unwrap(), vec![0x50, 0x03, 0x00, 0x32, 0x01, 0xF4]);
    assert_eq!(t.ecu.diag_session(), Session::Extended);
    assert_eq!(t.request(&write).unwrap(), vec![0x6E, 0xF1, 0x90]);
    // a VIN with an O (ISO 3779 leaves I, O, Q out) is refused, the old one kept
    let mut bad = write.clone();
    bad[5] = b'O';
    assert_eq!(t.request(&bad).unwrap(), vec![0x7F, 0x2E, 0x31]);
    // the wrong length is 0x13
    assert_eq!(t.request(&write[..10]).unwrap(), vec![0x7F, 0x2E, 0x13]);
    // stored by the driver as any record, then a hard reset
    let mut store = RamStorage::default();
    assert!(t.ecu.take_diag_dirty());
    hev_ecu::storage::store(&mut store, Block::Diagnostic, diag::DIAG_RECORD_VERSION, t.ecu.diag_record()).unwrap();
    assert_eq!(t.request(&[0x11, 0x01]).unwrap(), vec![0x51, 0x01]);
    // the reset once the response has gone, not before
    assert_eq!(t.ecu.diag_poll(t.now_us), None);
    assert_eq!(t.ecu.take_reset_request(), Some(Reset::Hard));
    let mut t = Tester::new(Ecu::from_storage(&mut store, 0), Config::default());
    assert_eq!(t.ecu.diag_session(), Session::Default, "10.2: the default session after a reset");
    let r = t.request(&[0x22, 0xF1, 0x90]).unwrap();
    assert_eq!(&r[3..], vin);
}

#[test]
fn a_calibration_write_needs_the_server_unlocked() {
    let mut t = tester();
    t.request(&[0x10, 0x03]).unwrap();
    // 11.7.4, Figure 19: supported and writable, then security (0x33)
    let v = 50.0f32.to_be_bytes();
    assert_eq!(t.request(&[0x2E, 0x02, 0x1E, v[0], v[1], v[2], v[3]]).unwrap(), vec![0x7F, 0x2E, 0x33]);
    // a live value is not writable: 0x31
    assert_eq!(t.request(&[0x2E, 0x01, 0x01, v[0], v[1], v[2], v[3]]).unwrap(), vec![0x7F, 0x2E, 0x31]);
    assert_eq!(t.ecu.calibration().charge_current_a, Calibration::default().charge_current_a);
    assert!(!t.ecu.take_calibration_dirty());
}

#[test]
fn the_mode_history_is_a_response_of_over_a_thousand_bytes_at_the_testers_pace() {
    // the tester asks for blocks of 8 CFs 5 ms apart (ISO 15765-2, 9.6.5)
    let mut t = Tester::new(
        Ecu::new(Calibration::default(), FaultMemory::default()),
        Config { block_size: 8, st_min: 5, ..Config::default() },
    );
    let r = t.request(&[0x22, 0x01, 0x0E]).unwrap();
    assert_eq!(r.len(), 3 + 1028);
    let cfs: Vec<u64> = t.sent.iter().filter(|(_, f)| f[0] >> 4 == 2).map(|(at, _)| *at).collect();
    // FF_DL 1031: the FF holds 6 bytes, then 1025 in 147 CFs
    assert_eq!(cfs.len(), 147);
    assert!(cfs.windows(2).all(|w| w[1] - w[0] >= 5000), "STmin 5 ms between any two CFs");
    let fcs = t.sent.len() - cfs.len() - 1;
    assert_eq!(fcs, 0, "the ECU sends no flow control of its own while it sends");
}

#[test]
fn a_tester_that_stops_mid_request_meets_n_cr() {
    let mut t = tester();
    // a first frame of a 20-byte 0x22 request, then nothing
    let ff = [0x10, 20, 0x22, 0xF1, 0x90, 0x01, 0x00, 0x01];
    t.ecu.diag_receive(t.now_us, diag::REQUEST_ID, &ff);
    let fc = t.ecu.diag_poll(t.now_us).unwrap();
    assert_eq!(&fc[..3], &[0x30, 0x00, 0x00], "FC.CTS, BS 0, STmin 0 (the ECU's ISOTP config)");
    // 9.8.2: N_Cr 1000 ms after the FC: the reception ends then, not before
    t.ecu.diag_poll(t.now_us + 999_999);
    assert_eq!(t.ecu.diag_counters().rx_failed, 0);
    t.ecu.diag_poll(t.now_us + 1_000_000);
    assert_eq!(t.ecu.diag_counters().rx_failed, 1);
    // and the ECU answers the next request
    assert_eq!(t.request(&[0x3E, 0x00]).unwrap(), vec![0x7E, 0x00]);
}

#[test]
fn a_functional_tester_present_with_sprmib_gets_no_answer() {
    let mut t = tester();
    t.request(&[0x10, 0x03]).unwrap();
    let last = t.now_us;
    assert_eq!(t.request_on(diag::FUNCTIONAL_ID, &[0x3E, 0x80], 200_000), None);
    // S3: the session held by requests, and 5000 ms after the last back to default
    t.ecu.diag_poll(last + 4_999_000);
    assert_eq!(t.ecu.diag_session(), Session::Extended);
    t.ecu.diag_poll(last + 5_000_000);
    assert_eq!(t.ecu.diag_session(), Session::Default);
}

#[test]
fn mode_changes_are_in_the_history() {
    let mut t = tester();
    // three steps: Startup stays Startup without inputs: no change yet
    for k in 0..3 {
        let _ = t.ecu.step(k * 10);
    }
    let r = t.request(&[0x22, 0x01, 0x0E]).unwrap();
    assert_eq!(u32::from_be_bytes(r[3..7].try_into().unwrap()), 0);
    assert!(r[7..].iter().all(|b| *b == 0), "unused entries are zero");
}

struct FakeClock(std::rc::Rc<std::cell::Cell<u64>>);
impl Clock for FakeClock {
    fn now_us(&mut self) -> u64 {
        self.0.get()
    }
}

/// A CAN device that takes `room` frames before it is full.
#[derive(Default)]
struct SmallCan {
    rx: std::collections::VecDeque<hev_protocol::CanFrame>,
    tx: Vec<hev_protocol::CanFrame>,
    room: usize,
}

impl embedded_can::nb::Can for SmallCan {
    type Frame = hev_protocol::CanFrame;
    type Error = embedded_can::ErrorKind;
    fn transmit(&mut self, f: &Self::Frame) -> nb::Result<Option<Self::Frame>, Self::Error> {
        if self.room == 0 {
            return Err(nb::Error::WouldBlock);
        }
        self.room -= 1;
        self.tx.push(*f);
        Ok(None)
    }
    fn receive(&mut self) -> nb::Result<Self::Frame, Self::Error> {
        self.rx.pop_front().ok_or(nb::Error::WouldBlock)
    }
}

#[test]
fn the_driver_sends_a_frame_the_device_refused_again_and_loses_none() {
    use embedded_can::{Frame as _, StandardId};
    let clock = std::rc::Rc::new(std::cell::Cell::new(0u64));
    let ecu = Ecu::new(Calibration::default(), FaultMemory::default());
    let mut d = EcuDriver::new(ecu, SmallCan::default(), FakeClock(clock.clone()), common::NullPin);
    let id = StandardId::new(diag::REQUEST_ID).unwrap();
    // the mode history: 149 frames, the device takes 10 a pass
    d.can().rx.push_back(hev_protocol::CanFrame::new(id, &[0x03, 0x22, 0x01, 0x0E, 0xCC, 0xCC, 0xCC, 0xCC]).unwrap());
    let mut frames = Vec::new();
    for pass in 0..200 {
        clock.set(pass * 100);
        d.can().room = 10;
        let _ = d.poll();
        for f in d.can().tx.drain(..) {
            if f.id() == embedded_can::Id::Standard(StandardId::new(diag::RESPONSE_ID).unwrap()) {
                frames.push(f.data().to_vec());
            }
        }
        if frames.len() == 1 {
            // the tester's flow control: all the rest, STmin 0
            d.can().rx.push_back(hev_protocol::CanFrame::new(id, &[0x30, 0, 0, 0xCC, 0xCC, 0xCC, 0xCC, 0xCC]).unwrap());
        }
    }
    assert_eq!(frames.len(), 1 + 147);
    for (k, f) in frames.iter().skip(1).enumerate() {
        assert_eq!(f[0], 0x20 | ((k as u8 + 1) & 0x0F), "CF {k}: no SN skipped");
    }
}

/// An ECU whose inputs never came: after 1030 ms its supervision times them
/// out (Startup → Safe, two lost-communication DTCs with freeze frames).
fn timed_out() -> Tester {
    let mut t = tester();
    for k in 0..=110 {
        let _ = t.ecu.step(k * 10);
    }
    assert_eq!(t.ecu.mode(), hev_ecu::Mode::Safe);
    t
}

#[test]
fn a_mode_change_is_in_the_history_with_its_time_and_modes() {
    let mut t = timed_out();
    let r = t.request(&[0x22, 0x01, 0x0E]).unwrap();
    assert_eq!(u32::from_be_bytes(r[3..7].try_into().unwrap()), 1, "one change");
    let e = &r[7..23];
    let at = u32::from_be_bytes(e[..4].try_into().unwrap());
    assert!((1030..=1100).contains(&at), "{at}");
    assert_eq!((e[4], e[5]), (hev_ecu::Mode::Startup.code(), hev_ecu::Mode::Safe.code()));
    assert!(r[23..].iter().all(|b| *b == 0));
}

#[test]
fn the_dtcs_of_a_timeout_read_by_status_snapshot_and_extended_data_and_cleared_one_by_one() {
    use hev_ecu::diag::{DtcSpec, dtc_number};
    use hev_ecu::faults::Dtc;
    let mut t = timed_out();
    let plant = dtc_number(Dtc::PlantTimeout).to_be_bytes();
    assert_eq!(DtcSpec::by_number(dtc_number(Dtc::PlantTimeout)).map(|d| d.dtc), Some(Dtc::PlantTimeout));
    // 12.3: 0x02 lists both, failing now (testFailed, warningIndicatorRequested, confirmed, ...)
    let r = t.request(&[0x19, 0x02, 0x01]).unwrap();
    assert_eq!(r.len(), 3 + 2 * 4, "{r:02X?}");
    assert!(r[3..].chunks(4).all(|e| e[3] == 0xAF), "{r:02X?}");
    assert_eq!(t.request(&[0x19, 0x01, 0x01]).unwrap(), [0x59, 0x01, 0xFF, 0x00, 0x00, 0x02]);
    // 0x04: the freeze frame of its first occurrence, six DIDs
    let r = t.request(&[0x19, 0x04, plant[1], plant[2], plant[3], 0x01]).unwrap();
    assert_eq!(&r[..8], &[0x59, 0x04, plant[1], plant[2], plant[3], 0xAF, 0x01, 6]);
    assert_eq!(r.len(), 8 + 6 * 2 + 4 + 1 + 4 * 4);
    // 0x06: one occurrence, aging 0 of 40, the CAN ID behind it (PLANT_Engine, 0x300)
    let r = t.request(&[0x19, 0x06, plant[1], plant[2], plant[3], 0xFF]).unwrap();
    assert_eq!(&r[6..11], &[0x01, 0x00, 0x01, 0x00, 40]);
    assert_eq!(&r[15..17], &[0x03, 0x00]);
    // a record number it has not: 0x31; a DTC it has not: 0x31
    assert_eq!(t.request(&[0x19, 0x06, plant[1], plant[2], plant[3], 0x02]).unwrap(), [0x7F, 0x19, 0x31]);
    assert_eq!(t.request(&[0x19, 0x04, 0x12, 0x34, 0x56, 0x01]).unwrap(), [0x7F, 0x19, 0x31]);
    // 12.2: one DTC cleared, the other kept; stored (the memory is dirty)
    assert!(t.ecu.take_faults_dirty());
    assert_eq!(t.request(&[0x14, plant[1], plant[2], plant[3]]).unwrap(), [0x54]);
    assert!(t.ecu.take_faults_dirty());
    assert_eq!(t.request(&[0x19, 0x01, 0xFF]).unwrap(), [0x59, 0x01, 0xFF, 0x00, 0x00, 0x01]);
    // the cleared one reads as never stored (0x50), in 0x04 without a record
    let r = t.request(&[0x19, 0x04, plant[1], plant[2], plant[3], 0x01]).unwrap();
    assert_eq!(r, [0x59, 0x04, plant[1], plant[2], plant[3], 0x50]);
    assert_eq!(t.request(&[0x14, 0x12, 0x34, 0x56]).unwrap(), [0x7F, 0x14, 0x31]);
}

/// A request to a bench's ECU at the bench's time (single frames, or a
/// multi-frame response taken whole with FC.CTS 0/0).
fn ask(b: &mut Bench, req: &[u8]) -> Vec<u8> {
    let mut tp: IsoTp<4095> = IsoTp::new(Config::default());
    tp.send(req).unwrap();
    let now = u64::from(b.now_ms) * 1000;
    for k in 0..200u64 {
        while let Some(f) = tp.poll(now + k) {
            b.ecu.diag_receive(now + k, diag::REQUEST_ID, &f);
        }
        while let Some(f) = b.ecu.diag_poll(now + k) {
            if let Some(Indication::Message) = tp.on_frame(now + k, &f, false) {
                return tp.message().to_vec();
            }
        }
    }
    panic!("no response to {req:02X?}")
}

fn unlock_bench(b: &mut Bench) {
    assert_eq!(&ask(b, &[0x10, 0x03])[..2], &[0x50, 0x03]);
    let seed = ask(b, &[0x27, 0x01]);
    let key = hev_ecu::uds::bench_key(u32::from_be_bytes(seed[2..6].try_into().unwrap())).to_be_bytes();
    assert_eq!(ask(b, &[0x27, 0x02, key[0], key[1], key[2], key[3]]), [0x67, 0x02]);
}

#[test]
fn the_actuator_test_runs_its_phases_reports_them_and_stops_if_the_car_moves() {
    use hev_ecu::diag::{ACTUATOR_TEST_PHASE_MS, ROUTINE_BAND_TEST};
    let mut b = Bench::new();
    b.run_ms(1_500);
    unlock_bench(&mut b);
    let rid = ROUTINE_BAND_TEST.to_be_bytes();
    assert_eq!(ask(&mut b, &[0x31, 0x03, rid[0], rid[1]]), [0x71, 0x03, rid[0], rid[1], 0xFF, 0, 0, 0], "never run");
    assert_eq!(ask(&mut b, &[0x31, 0x01, rid[0], rid[1]]), [0x71, 0x01, rid[0], rid[1], 0, 0, 0, 0]);
    let cal = *b.ecu.calibration();
    b.run_ms(900);
    assert_eq!(b.ecu.command().sun_band_force_n, cal.sun_band_apply_n, "phase 0: the sun band");
    assert_eq!(b.ecu.command().mg_switch, hev_ecu::MgSwitch::Grounded);
    let r = ask(&mut b, &[0x31, 0x03, rid[0], rid[1]]);
    assert_eq!(&r[4..6], &[0, 0]);
    assert_eq!(u16::from_be_bytes([r[6], r[7]]), 900);
    // at 1000 ms exactly the sun band's phase is over: it ramps off
    b.run_ms(100);
    assert!(b.ecu.command().sun_band_force_n < cal.sun_band_apply_n, "phase 0 ends at 1000 ms");
    b.run_ms(ACTUATOR_TEST_PHASE_MS - 100);
    assert_eq!(b.ecu.command().ring_band_force_n, cal.ring_band_apply_n, "phase 1: the ring band");
    assert!(b.ecu.command().sun_band_force_n <= cal.band_released_n);
    assert_eq!(&ask(&mut b, &[0x31, 0x03, rid[0], rid[1]])[4..8], &[0, 1, 0x07, 0x6C], "1900 ms, phase 1");
    b.run_ms(100);
    assert_eq!(&ask(&mut b, &[0x31, 0x03, rid[0], rid[1]])[4..8], &[1, 2, 0x07, 0xD0], "completed at 2000 ms exactly");
    // started again, then the car rolls: aborted, Table 1 back
    ask(&mut b, &[0x31, 0x01, rid[0], rid[1]]);
    b.run_ms(300);
    b.car.vehicle_kph = 5.0;
    b.run_ms(100);
    let r = ask(&mut b, &[0x31, 0x03, rid[0], rid[1]]);
    assert_eq!(r[4], 2, "aborted: {r:02X?}");
    // and it is not started while the car moves (14.2.4: 0x22)
    assert_eq!(ask(&mut b, &[0x31, 0x01, rid[0], rid[1]]), [0x7F, 0x31, 0x22]);
    assert_eq!(ask(&mut b, &[0x31, 0x01, 0x12, 0x34]), [0x7F, 0x31, 0x31]);
    assert_eq!(ask(&mut b, &[0x31, 0x01, rid[0], rid[1], 0x00]), [0x7F, 0x31, 0x13]);
}

#[test]
fn control_dtc_setting_off_holds_the_dtcs_and_on_lets_them_set() {
    let mut b = Bench::new();
    b.run_ms(1_500);
    ask(&mut b, &[0x10, 0x03]);
    assert_eq!(ask(&mut b, &[0x85, 0x02]), [0xC5, 0x02]);
    b.plant_on = false;
    b.run_ms(200);
    assert_eq!(b.ecu.mode(), hev_ecu::Mode::Safe, "the supervision acts");
    assert!(b.ecu.faults().records.is_empty(), "but no DTC is set (10.10)");
    assert_eq!(ask(&mut b, &[0x85, 0x01]), [0xC5, 0x01]);
    b.plant_on = true;
    b.run_ms(300);
    b.plant_on = false;
    b.run_ms(200);
    assert!(b.ecu.faults().is_active(hev_ecu::faults::Dtc::PlantTimeout));
}

#[test]
fn communication_control_stops_what_the_ecu_sends_and_what_it_takes() {
    let mut b = Bench::new();
    b.run_ms(1_500);
    assert!(!b.last.is_empty());
    ask(&mut b, &[0x10, 0x03]);
    // 10.5: enableRxAndDisableTx, normal communication messages
    assert_eq!(ask(&mut b, &[0x28, 0x01, 0x01]), [0x68, 0x01]);
    b.run_ms(50);
    assert!(b.last.is_empty(), "no frames while Tx is off");
    assert_eq!(ask(&mut b, &[0x28, 0x00, 0x01]), [0x68, 0x00]);
    b.run_ms(20);
    assert!(!b.last.is_empty());
    // disableRxAndTx: the inputs are not taken, so they time out
    let ignored = b.ecu.counters().ignored;
    assert_eq!(ask(&mut b, &[0x28, 0x03, 0x01]), [0x68, 0x03]);
    b.run_ms(100);
    assert!(b.ecu.counters().ignored > ignored + 20);
    assert_eq!(b.ecu.mode(), hev_ecu::Mode::Safe);
}

#[test]
fn the_security_delay_runs_again_at_power_up_with_the_attempts_on_record() {
    let mut store = RamStorage::default();
    let rec = diag::DiagRecord { failed_attempts: hev_ecu::uds::MAX_ATTEMPTS, ..Default::default() };
    hev_ecu::storage::store(&mut store, Block::Diagnostic, diag::DIAG_RECORD_VERSION, &rec).unwrap();
    let mut b = Bench::with(Ecu::from_storage(&mut store, 0));
    ask(&mut b, &[0x10, 0x03]);
    assert_eq!(ask(&mut b, &[0x27, 0x01]), [0x7F, 0x27, 0x37]);
    b.run_ms(hev_ecu::uds::SECURITY_DELAY_MS - 10);
    ask(&mut b, &[0x3E, 0x00]);
    assert_eq!(ask(&mut b, &[0x27, 0x01]), [0x7F, 0x27, 0x37]);
    b.run_ms(10);
    assert_eq!(&ask(&mut b, &[0x27, 0x01])[..2], &[0x67, 0x01]);
    assert!(b.ecu.take_diag_dirty(), "the attempts start over, stored");
    assert_eq!(b.ecu.diag_record().failed_attempts, 0);
}

#[test]
fn the_transports_books_and_deadlines() {
    let mut t = tester();
    // another ID is not the ECU's
    t.ecu.diag_receive(0, 0x123, &[0x02, 0x3E, 0x00, 0xCC, 0xCC, 0xCC, 0xCC, 0xCC]);
    assert_eq!(t.ecu.diag_poll(0), None);
    assert_eq!(t.ecu.diag_deadline_us(), None, "idle");
    // a long response nobody takes: the FF, then N_Bs (1000 ms), counted
    t.ecu.diag_receive(0, diag::REQUEST_ID, &[0x03, 0x22, 0x01, 0x0E, 0xCC, 0xCC, 0xCC, 0xCC]);
    assert_eq!(t.ecu.diag_deadline_us(), Some(0), "a response to send");
    assert_eq!(t.ecu.diag_poll(0).map(|f| f[0] >> 4), Some(1));
    assert_eq!(t.ecu.diag_deadline_us(), Some(1_000_000), "N_Bs");
    assert_eq!(t.ecu.diag_poll(999_999), None);
    assert_eq!(t.ecu.diag_counters().tx_failed, 0);
    assert_eq!(t.ecu.diag_poll(1_000_000), None);
    assert_eq!(t.ecu.diag_counters().tx_failed, 1);
    assert_eq!(t.ecu.diag_counters().responses, 1);
    // 0x11 with the SPRMIB: no response, the reset all the same (and no transport failure)
    t.ecu.diag_receive(2_000_000, diag::REQUEST_ID, &[0x02, 0x11, 0x81, 0xCC, 0xCC, 0xCC, 0xCC, 0xCC]);
    assert_eq!(t.ecu.diag_deadline_us(), Some(0), "the reset to hand over");
    assert_eq!(t.ecu.diag_poll(2_000_000), None);
    assert_eq!(t.ecu.take_reset_request(), Some(Reset::Hard));
    assert_eq!(t.ecu.diag_counters().tx_failed, 1);
    assert_eq!(t.ecu.diag_deadline_us(), None);
}

#[test]
fn st_min_counts_from_when_the_driver_sent_the_frame() {
    let mut t = tester();
    t.ecu.diag_receive(0, diag::REQUEST_ID, &[0x03, 0x22, 0x01, 0x0E, 0xCC, 0xCC, 0xCC, 0xCC]);
    assert_eq!(t.ecu.diag_poll(0).map(|f| f[0] >> 4), Some(1));
    t.ecu.diag_receive(100, diag::REQUEST_ID, &[0x30, 0x00, 0x05, 0xCC, 0xCC, 0xCC, 0xCC, 0xCC]);
    assert_eq!(t.ecu.diag_poll(100).map(|f| f[0]), Some(0x21));
    // the device put it on the bus 700 us later
    t.ecu.diag_frame_sent(800);
    assert_eq!(t.ecu.diag_poll(5_100), None);
    assert_eq!(t.ecu.diag_poll(5_800).map(|f| f[0]), Some(0x22));
}

#[test]
fn the_identity_the_board_gives_and_the_calibration_written_to_be_stored() {
    let mut t = tester();
    t.ecu.set_identity(diag::Identity { serial: "AN386-7", software_version: "hev 9.9" });
    let r = t.request(&[0x22, 0xF1, 0x8C, 0xF1, 0x95]).unwrap();
    assert_eq!(&r[3..19], b"AN386-7         ");
    assert_eq!(&r[21..28], b"hev 9.9");
    assert_eq!(r.len(), 3 + 16 + 2 + 40, "each at its DID's fixed length");
    // a serial longer than its 16 bytes is cut to them, not passed on whole
    t.ecu.set_identity(diag::Identity { serial: "0123456789ABCDEF-overlong", software_version: "hev 9.9" });
    assert_eq!(t.request(&[0x22, 0xF1, 0x8C]).unwrap(), [&[0x62, 0xF1, 0x8C][..], b"0123456789ABCDEF"].concat());
    // a VIN is the diagnostic record's, not the calibration's
    t.request(&[0x10, 0x03]).unwrap();
    let mut w = vec![0x2E, 0xF1, 0x90];
    w.extend_from_slice(b"1HEVRXG0000000029");
    assert_eq!(t.request(&w).unwrap(), [0x6E, 0xF1, 0x90]);
    assert!(!t.ecu.take_calibration_dirty());
    assert!(t.ecu.take_diag_dirty());
    let seed = t.request(&[0x27, 0x01]).unwrap();
    let key = hev_ecu::uds::bench_key(u32::from_be_bytes(seed[2..6].try_into().unwrap())).to_be_bytes();
    t.request(&[0x27, 0x02, key[0], key[1], key[2], key[3]]).unwrap();
    let v = 42.0f32.to_be_bytes();
    assert_eq!(t.request(&[0x2E, 0x02, 0x1E, v[0], v[1], v[2], v[3]]).unwrap(), [0x6E, 0x02, 0x1E]);
    assert_eq!(t.ecu.calibration().charge_current_a, 42.0);
    assert!(t.ecu.take_calibration_dirty(), "to be stored");
    assert!(!t.ecu.take_calibration_dirty());
    assert!(!t.ecu.take_diag_dirty());
}

#[test]
fn the_snapshot_record_holds_each_freeze_frame_value_under_its_did() {
    // 0x19 0x04 (ISO 14229-1 12.3.5.4): DTCSnapshotRecordNumber 0x01, its six
    // DIDs, each value as 0x22 reads it; distinct values so that none can
    // stand in for another
    use hev_ecu::diag::{SNAPSHOT_DIDS, did, dtc_number};
    use hev_ecu::faults::Dtc;
    let mut b = Bench::new();
    b.car.engine_rpm = 1234.5;
    b.car.vehicle_kph = 12.5;
    b.car.soc_pct = 61.25;
    b.driver.throttle_pct = 7.5;
    b.run_ms(1_000);
    b.plant_on = false;
    b.run_ms(200);
    assert!(b.ecu.faults().is_active(Dtc::PlantTimeout));
    let f = b.ecu.faults().records.iter().find(|r| r.dtc == Dtc::PlantTimeout).unwrap().freeze;
    let n = dtc_number(Dtc::PlantTimeout).to_be_bytes();
    let r = ask(&mut b, &[0x19, 0x04, n[1], n[2], n[3], 0x01]);
    assert_eq!(&r[6..8], &[0x01, 6]);
    let mut at = 8;
    for id in SNAPSHOT_DIDS {
        assert_eq!(u16::from_be_bytes([r[at], r[at + 1]]), id);
        at += 2;
        let len = if id == did::ACTIVE_MODE { 1 } else { 4 };
        let v = &r[at..at + len];
        at += len;
        let f32_of = |v: &[u8]| f32::from_be_bytes(v.try_into().unwrap());
        match id {
            did::ECU_TIME => assert_eq!(u32::from_be_bytes(v.try_into().unwrap()), f.time_ms),
            did::ACTIVE_MODE => assert_eq!(v[0], f.mode.code()),
            did::ENGINE_SPEED => assert_eq!(f32_of(v), 1234.5),
            did::VEHICLE_SPEED => assert_eq!(f32_of(v), 12.5),
            did::SOC => assert_eq!(f32_of(v), 61.25),
            did::THROTTLE_PEDAL => assert_eq!(f32_of(v), 7.5),
            other => panic!("an unexpected snapshot DID {other:#06x}"),
        }
    }
    assert_eq!(at, r.len());
    assert!((1000..1200).contains(&f.time_ms), "{}", f.time_ms);
}

#[test]
fn three_wrong_keys_to_the_ecu_give_0x35_0x35_0x36_and_the_count_is_stored() {
    // 10.4.1 with the ECU's own attempt counter (the diagnostic record)
    let mut b = Bench::new();
    b.run_ms(1_000);
    ask(&mut b, &[0x10, 0x03]);
    for (k, nrc) in [(1u8, 0x35), (2, 0x35), (3, 0x36)] {
        let seed = ask(&mut b, &[0x27, 0x01]);
        let key = (hev_ecu::uds::bench_key(u32::from_be_bytes(seed[2..6].try_into().unwrap())) ^ 1).to_be_bytes();
        assert_eq!(ask(&mut b, &[0x27, 0x02, key[0], key[1], key[2], key[3]]), [0x7F, 0x27, nrc], "key {k}");
        assert_eq!(b.ecu.diag_record().failed_attempts, k);
    }
    assert!(b.ecu.take_diag_dirty());
}

#[test]
fn read_dtc_information_by_mask_and_the_supported_list_with_every_status() {
    // 12.3.5: 0x02 reports the DTCs whose status has a bit of the mask;
    // 0x0A every DTC the ECU supports, each with its status (0x50 never stored)
    use hev_ecu::diag::{DTCS, dtc_number};
    use hev_ecu::faults::Dtc;
    let mut b = Bench::new();
    b.run_ms(1_000);
    b.plant_on = false;
    b.run_ms(200);
    b.plant_on = true;
    b.run_ms(1_000);
    // healed: pending, confirmed, …SinceLastClear, …ThisOperationCycle (0x2E)
    let n = dtc_number(Dtc::PlantTimeout).to_be_bytes();
    let status = b.ecu.faults().status_of(Dtc::PlantTimeout);
    assert_eq!(status, 0x2E);
    assert_eq!(ask(&mut b, &[0x19, 0x02, 0x01]), [0x59, 0x02, 0xFF], "testFailed: none now");
    assert_eq!(ask(&mut b, &[0x19, 0x02, 0x08]), [0x59, 0x02, 0xFF, n[1], n[2], n[3], 0x2E], "confirmed");
    assert_eq!(ask(&mut b, &[0x19, 0x01, 0x80]), [0x59, 0x01, 0xFF, 0x00, 0x00, 0x00], "no warning lamp");
    let r = ask(&mut b, &[0x19, 0x0A]);
    assert_eq!(r.len(), 3 + 4 * DTCS.len());
    for (d, e) in DTCS.iter().zip(r[3..].chunks(4)) {
        let want = if d.dtc == Dtc::PlantTimeout { 0x2E } else { 0x50 };
        assert_eq!(e, [&dtc_number(d.dtc).to_be_bytes()[1..], &[want]].concat(), "{:?}", d.dtc);
    }
    // 0x14 all groups: nothing stored any more
    assert_eq!(ask(&mut b, &[0x14, 0xFF, 0xFF, 0xFF]), [0x54]);
    assert!(b.ecu.faults().records.is_empty());
    assert!(ask(&mut b, &[0x19, 0x0A])[3..].chunks(4).all(|e| e[3] == 0x50));
}

#[test]
fn the_actuator_test_stops_on_request_and_needs_the_car_below_the_standstill_speed() {
    use hev_ecu::diag::ROUTINE_BAND_TEST;
    let rid = ROUTINE_BAND_TEST.to_be_bytes();
    let mut b = Bench::new();
    b.run_ms(1_500);
    unlock_bench(&mut b);
    // 14.2.4: stopping what is not running is out of sequence
    assert_eq!(ask(&mut b, &[0x31, 0x02, rid[0], rid[1]]), [0x7F, 0x31, 0x24]);
    ask(&mut b, &[0x31, 0x01, rid[0], rid[1]]);
    b.run_ms(500);
    assert_eq!(ask(&mut b, &[0x31, 0x02, rid[0], rid[1]]), [0x71, 0x02, rid[0], rid[1], 3, 0, 0x01, 0xF4]);
    b.run_ms(100);
    assert_eq!(b.ecu.command().sun_band_force_n, 0.0, "stopped: Table 1 back (the bands released at a stop)");
    // at exactly the 1 km/h standstill speed the car counts as moving
    b.car.vehicle_kph = 1.0;
    b.run_ms(100);
    assert_eq!(ask(&mut b, &[0x31, 0x01, rid[0], rid[1]]), [0x7F, 0x31, 0x22]);
    b.car.vehicle_kph = 0.99;
    b.run_ms(100);
    assert_eq!(&ask(&mut b, &[0x31, 0x01, rid[0], rid[1]])[..5], &[0x71, 0x01, rid[0], rid[1], 0]);
}

#[test]
fn every_live_did_reads_the_value_it_names() {
    // 11.2 ReadDataByIdentifier: the live values, each distinct, read back
    // as the ECU holds them (its inputs' last good values, its command)
    let mut b = Bench::new();
    b.car.engine_rpm = 1234.5;
    b.car.vehicle_kph = 23.5;
    b.car.soc_pct = 61.25;
    b.car.mg_rpm = -345.5;
    b.car.discharge_limit_a = 87.0;
    b.car.charge_limit_a = 43.0;
    b.driver.throttle_pct = 17.5;
    b.run_ms(1_500);
    let f32_did = |b: &mut Bench, id: u16| {
        let r = ask(b, &[0x22, (id >> 8) as u8, id as u8]);
        assert_eq!(&r[..3], &[0x62, (id >> 8) as u8, id as u8]);
        f32::from_be_bytes(r[3..7].try_into().unwrap())
    };
    let u32_did = |b: &mut Bench, id: u16| {
        let r = ask(b, &[0x22, (id >> 8) as u8, id as u8]);
        u32::from_be_bytes(r[3..7].try_into().unwrap())
    };
    let mode = ask(&mut b, &[0x22, 0x01, 0x00]);
    assert_eq!(mode, [0x62, 0x01, 0x00, b.ecu.mode().code()]);
    assert_eq!(b.ecu.mode(), hev_ecu::Mode::IceOnly);
    assert_eq!(f32_did(&mut b, 0x0101), 61.25);
    assert_eq!(f32_did(&mut b, 0x0102), 1234.5);
    assert_eq!(f32_did(&mut b, 0x0103), 23.5);
    assert_eq!(f32_did(&mut b, 0x0104), -345.5);
    let c = *b.ecu.command();
    assert_eq!(f32_did(&mut b, 0x0105), c.mg_current_a);
    assert_eq!(f32_did(&mut b, 0x0106), 87.0);
    assert_eq!(f32_did(&mut b, 0x0107), 43.0);
    assert_eq!(f32_did(&mut b, 0x0108), c.throttle_pct);
    assert_eq!(c.throttle_pct, 17.5, "ICE only passes the pedal");
    assert_eq!(f32_did(&mut b, 0x0109), c.sun_band_force_n);
    assert_eq!(c.sun_band_force_n, b.ecu.calibration().sun_band_apply_n);
    assert_eq!(f32_did(&mut b, 0x010A), c.ring_band_force_n);
    assert_eq!(u32_did(&mut b, 0x010B), 0, "no deadline missed");
    let accepted = b.ecu.counters().accepted;
    assert!(accepted > 100);
    assert_eq!(u32_did(&mut b, 0x010C), accepted);
    assert_eq!(u32_did(&mut b, 0x010D), 0);
    assert_eq!(f32_did(&mut b, 0x010F), 17.5);
    assert_eq!(u32_did(&mut b, 0x0110), b.now_ms);
    // Charging at a stop: the ring band and a generating current
    b.car.vehicle_kph = 0.0;
    b.car.mg_rpm = 3300.0;
    b.driver.throttle_pct = 5.0;
    b.run_ms(3_000);
    assert_eq!(b.ecu.mode(), hev_ecu::Mode::Charging);
    let c = *b.ecu.command();
    assert!(c.mg_current_a < -1.0, "{}", c.mg_current_a);
    assert_eq!(f32_did(&mut b, 0x0105), c.mg_current_a);
    assert_eq!(f32_did(&mut b, 0x010A), b.ecu.calibration().ring_band_apply_n);
    // two overruns reported by the driver, three frames of a wrong length
    b.ecu.report_step_time(b.now_ms, 5_000);
    b.ecu.report_step_time(b.now_ms, 5_000);
    for _ in 0..3 {
        b.ecu.receive(b.now_ms, hev_protocol::messages::PlantEngine::ID, false, &[0u8; 3]);
    }
    assert_eq!(u32_did(&mut b, 0x010B), 2);
    assert_eq!(u32_did(&mut b, 0x010D), 3);
}

/// The SecOC keys through RoutineControl 0x0202 (an end-of-line tool's
/// provisioning): started only in the extended session and unlocked, the
/// option record exactly three keys and none an erased part's; the keys
/// never read back; the trip goes on for the same keys and starts again
/// for new ones; and nothing goes out under the new trip before it is
/// stored.
#[test]
fn secoc_keys_are_provisioned_by_routine_0x0202_stored_before_use_and_never_read_back() {
    use hev_ecu::diag::{ROUTINE_SECOC_PROVISION, SECOC_KEYS_LEN};
    use hev_ecu::secure::{SECOC_RECORD_VERSION, SecOcRecord};
    use hev_protocol::messages::{EcuActuatorCommandAuth, EcuMgCommandAuth};
    use hev_protocol::secured::{self, RigKeys};
    let rid = ROUTINE_SECOC_PROVISION.to_be_bytes();
    let keys = RigKeys::derived(7);
    let option = |k: &RigKeys| [k.driver, k.ecu, k.plant].concat();
    let start = |k: &[u8]| [&[0x31, 0x01, rid[0], rid[1]][..], k].concat();
    let mut b = Bench::new();
    b.run_ms(1_500);
    // results in any session: not provisioned
    assert_eq!(ask(&mut b, &[0x31, 0x03, rid[0], rid[1]]), [0x71, 0x03, rid[0], rid[1], 0, 0, 0]);
    // started in the default session (14.2, Figure 6): 0x7E; locked: 0x33
    assert_eq!(ask(&mut b, &start(&option(&keys))), [0x7F, 0x31, 0x7E]);
    assert_eq!(&ask(&mut b, &[0x10, 0x03])[..2], &[0x50, 0x03]);
    assert_eq!(ask(&mut b, &start(&option(&keys))), [0x7F, 0x31, 0x33]);
    unlock_bench(&mut b);
    // the option record: exactly 48 bytes (0x13), no key of an erased part (0x31)
    assert_eq!(ask(&mut b, &start(&option(&keys)[..SECOC_KEYS_LEN - 1])), [0x7F, 0x31, 0x13]);
    assert_eq!(ask(&mut b, &start(&[option(&keys), vec![0]].concat())), [0x7F, 0x31, 0x13]);
    for erased in [0x00u8, 0xFF] {
        let mut o = option(&keys);
        o[16..32].fill(erased);
        assert_eq!(ask(&mut b, &start(&o)), [0x7F, 0x31, 0x31], "an ECU key of {erased:#04X}s");
    }
    assert!(!b.ecu.secoc_provisioned(), "nothing refused changed anything");
    // provisioned: trip 1
    assert_eq!(ask(&mut b, &start(&option(&keys))), [0x71, 0x01, rid[0], rid[1], 1, 0, 1]);
    assert!(b.ecu.secoc_provisioned());
    // not yet stored: no sync and no PDU goes out
    let secured_ids = [secured::SYNC_ID, EcuActuatorCommandAuth::ID, EcuMgCommandAuth::ID];
    for k in 0..5 {
        b.tick();
        assert!(!b.last.iter().any(|m| secured_ids.contains(&m.id())), "step {k} sent under an unstored trip");
    }
    // stored (as EcuDriver::persist does): the sync with trip 1, then PDUs
    assert!(b.ecu.take_secoc_dirty());
    let stored = *b.ecu.secoc_record().unwrap();
    assert_eq!((stored.trip, stored.keys()), (1, keys));
    let mut s = RamStorage::default();
    hev_ecu::storage::store(&mut s, Block::SecOc, SECOC_RECORD_VERSION, &stored).unwrap();
    b.tick();
    let sync = b.last.iter().find(|m| m.id() == secured::SYNC_ID).expect("the first sync");
    assert_eq!(u16::from_le_bytes([sync.as_bytes()[0], sync.as_bytes()[1]]), 1, "trip 1");
    assert!(b.last.iter().any(|m| m.id() == EcuActuatorCommandAuth::ID));
    // the same keys again: the trip goes on; new keys: it starts again
    assert_eq!(ask(&mut b, &start(&option(&keys))), [0x71, 0x01, rid[0], rid[1], 1, 0, 2]);
    let other = RigKeys::derived(8);
    assert_eq!(ask(&mut b, &start(&option(&other))), [0x71, 0x01, rid[0], rid[1], 1, 0, 1]);
    assert_eq!(b.ecu.secoc_record().map(SecOcRecord::keys), Some(other));
    // results: provisioned and the trip, seven bytes, no key; stop: 0x12
    assert_eq!(ask(&mut b, &[0x31, 0x03, rid[0], rid[1]]), [0x71, 0x03, rid[0], rid[1], 1, 0, 1]);
    assert_eq!(ask(&mut b, &[0x31, 0x02, rid[0], rid[1]]), [0x7F, 0x31, 0x12]);
    // no data identifier reads a key back
    for d in DIDS {
        let r = ask(&mut b, &[0x22, (d.id >> 8) as u8, d.id as u8]);
        for k in [other.driver, other.ecu, other.plant] {
            assert!(!r.windows(16).any(|w| w == k), "{} reads a key", d.name);
        }
    }
}
