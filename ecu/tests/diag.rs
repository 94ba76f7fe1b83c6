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
    assert_eq!(DIDS.iter().filter(|d| d.group == DidGroup::Calibration).count(), 41);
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
    let mut d = EcuDriver::new(ecu, SmallCan::default(), FakeClock(clock.clone()), NoPin);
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

struct NoPin;
impl embedded_hal::digital::ErrorType for NoPin {
    type Error = core::convert::Infallible;
}
impl embedded_hal::digital::OutputPin for NoPin {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        Ok(())
    }
}
