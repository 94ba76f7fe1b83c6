//! The ECU firmware on Linux: the same core and driver as on a chip, over
//! the SocketCAN adapter (filters for exactly the frames the ECU reads),
//! the wall clock, files for the calibration and fault memory, and a lamp
//! that logs.
use std::path::Path;
use std::time::{Duration, Instant};

use hev_ecu::diag::Identity;
use hev_ecu::driver::{Clock, EcuDriver, Poll};
use hev_ecu::{Ecu, Mode};
use hev_sim::closed_loop::SimClock;

use crate::HostError;
use crate::socket::{Accept, SocketBus, Wait};
use crate::storage::QueuedStorage;

/// Microseconds since the runner started.
pub struct WallClock(Instant);

impl Clock for WallClock {
    fn now_us(&mut self) -> u64 {
        self.0.elapsed().as_micros() as u64
    }
}

/// The malfunction indicator lamp on a host: a line on stderr when it changes.
#[derive(Default)]
pub struct LoggedLamp {
    on: Option<bool>,
}

impl embedded_hal::digital::ErrorType for LoggedLamp {
    type Error = core::convert::Infallible;
}

impl embedded_hal::digital::OutputPin for LoggedLamp {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        if self.on != Some(false) {
            if self.on.is_some() {
                eprintln!("hev ecu: MIL off");
            }
            self.on = Some(false);
        }
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        if self.on != Some(true) {
            eprintln!("hev ecu: MIL on");
            self.on = Some(true);
        }
        Ok(())
    }
}

/// What a run of the host ECU did.
#[derive(Debug)]
pub struct EcuRunReport {
    /// Control steps run.
    pub steps: u64,
    /// Frames received.
    pub received: u64,
    /// Frames sent.
    pub sent: u64,
    /// Frames the socket refused.
    pub send_failed: u64,
    /// Frames the kernel dropped from the ECU's receive queue (SO_RXQ_OVFL).
    pub kernel_drops: u32,
    /// Lateness of each step behind its deadline, microseconds: p50, p99, max.
    pub lateness_us: (u64, u64, u64),
    /// Steps that took longer than the calibration's budget (each sets the
    /// DeadlineMiss DTC; the first few are named on stderr as they happen).
    pub deadline_misses: u32,
    /// The longest step, µs.
    pub longest_step_us: u32,
    /// Final mode.
    pub mode: Mode,
    /// DTCs stored.
    pub dtcs: usize,
    /// System calls on the socket over the run (reads and sends).
    pub socket_calls: u64,
    /// Times the process blocked and was woken over the run.
    pub wakeups: u64,
    /// Diagnostic requests served (UDS over ISO-TP, 0x7E0/0x7DF).
    pub diag_requests: u32,
    /// Resets a tester asked for (0x11), each a restart from the records.
    pub resets: u32,
    /// Records handed to the storage (each a durable write off the task).
    pub records_written: u64,
    /// What SecOC saw (#31).
    pub secoc: hev_ecu::secure::SecOcStatus,
}

struct Counts {
    steps: u64,
    received: u64,
    sent: u64,
    send_failed: u64,
    records: u64,
}

/// Reports the controller's state (from the socket's error frames) to the
/// ECU, and says so on stderr when it changes.
fn sync_controller(driver: &mut EcuDriver<SocketBus, impl Clock, LoggedLamp>) {
    let was = driver.ecu.controller_state();
    driver.sync_controller_state();
    let now = driver.ecu.controller_state();
    if now != was {
        eprintln!("hev ecu: CAN controller {was:?} -> {now:?}");
    }
}

/// Stores the records that changed; returns how many went to the storage.
fn store(driver: &mut EcuDriver<SocketBus, impl Clock, LoggedLamp>, storage: &mut QueuedStorage) -> u64 {
    match driver.persist(storage) {
        Ok(n) => n as u64,
        Err(e) => {
            eprintln!("hev ecu: cannot store a record: {e:?}");
            0
        }
    }
}

/// An ECU as at power-up: its records read back (a queued record counts).
fn boot(storage: &mut QueuedStorage, identity: Identity) -> Ecu {
    let mut ecu = Ecu::from_storage(storage, 0);
    ecu.set_identity(identity);
    ecu
}

/// A reset a tester asked for (0x11), once its response has gone: the
/// records stored, then the ECU made again from them, as at power-up.
/// Returns whether it reset.
fn reset_if_asked(
    driver: &mut EcuDriver<SocketBus, impl Clock, LoggedLamp>,
    storage: &mut QueuedStorage,
    identity: Identity,
    lockstep: bool,
    c: &mut Counts,
) -> bool {
    let Some(r) = driver.take_reset_request() else { return false };
    c.records += store(driver, storage);
    let requests = driver.ecu.diag_counters().requests;
    driver.restart(boot(storage, identity));
    if !lockstep {
        // on the wall clock the schedule starts from the restart
        driver.start_now();
    }
    eprintln!("hev ecu: {r:?} reset by a tester after {requests} requests: restarted from the records");
    true
}

/// Runs the ECU on a SocketCAN interface for `duration` of wall time
/// (forever if None). Real time: the 10 ms task on absolute deadlines.
/// Lockstep: one step per PLANT_Sync, at the tick's simulated time.
///
/// `clock_start_ms` is the controller's clock at its start: its `u32`
/// milliseconds wrap after 49.7 days, and a start near 2^32 puts the wrap
/// into a run (a reset by a tester starts the clock at 0 again, as a
/// chip's does).
pub fn run(
    iface: &str,
    storage_dir: &Path,
    duration: Option<Duration>,
    lockstep: bool,
    identity: Identity,
    clock_start_ms: u64,
) -> Result<EcuRunReport, HostError> {
    // Lockstep blocks up to 1 ms for a frame: no busy loop, and the sync
    // frame is answered as soon as it arrives.
    let wait = if lockstep { Wait::Timeout(Duration::from_millis(1)) } else { Wait::NonBlocking };
    let socket = SocketBus::open(iface, Accept::Node("ECU"), wait)?;
    std::fs::create_dir_all(storage_dir)
        .map_err(|source| HostError::Storage { path: storage_dir.to_path_buf(), source })?;
    // written off the 10 ms task: a durable write's fsyncs take as long as
    // the disk makes them
    let mut storage = QueuedStorage::new(storage_dir.to_path_buf());
    let ecu = boot(&mut storage, identity);
    // what a supervisor (a test, a script) waits for before it starts the plant
    eprintln!(
        "hev ecu: ready on {iface} ({}), records in {}",
        if lockstep { "lockstep" } else { "real time" },
        storage_dir.display()
    );
    let start = Instant::now();
    let wakeups_at_start = crate::socket::wakeups();
    let over = |start: Instant| crate::stop_requested() || duration.is_some_and(|d| start.elapsed() >= d);
    let mut c = Counts { steps: 0, received: 0, sent: 0, send_failed: 0, records: 0 };
    let mut lateness = hev_sim::histogram::MicrosHistogram::default();
    let mut longest_step_us = 0u32;
    let mut dtc_log = DtcLog::restored(&ecu);
    let (mut diag_requests, mut resets) = (0u32, 0u32);
    let (ecu, bus) = if lockstep {
        let sim = SimClock::default();
        // frames before the first tick are stamped at the clock's start
        sim.set_us(clock_start_ms * 1000);
        let mut driver = EcuDriver::new(ecu, socket, sim.clone(), LoggedLamp::default());
        driver.set_uptime_ms(clock_start_ms);
        let mut before_first_tick = Some(HeldFrames::default());
        while !over(start) {
            if let Some(held) = before_first_tick.as_mut() {
                // The clock is the plant's: until its first PLANT_Sync the
                // ECU does not know the time (started mid-run, as after a
                // power cycle while the plant runs on). What arrives is
                // held and taken at the first tick's time, not stamped at
                // the clock's start, tens of seconds before the tick, which
                // would time the inputs out at the first step.
                let Some(f) = held.receive(&mut driver) else { continue };
                c.received += 1;
                if let Some(tick) = first_tick_in(&f) {
                    sim.set_us((clock_start_ms + u64::from(tick) * 10) * 1000);
                    for f in held.frames.drain(..).chain([f]) {
                        driver.take_frame(&f);
                    }
                    before_first_tick = None;
                } else {
                    held.push(f);
                    continue;
                }
            } else if driver.receive_one() {
                c.received += 1;
            }
            sync_controller(&mut driver);
            if let Some(tick) = driver.ecu.sync_pending() {
                // the tick's time on the controller's clock, 64 bits here
                // (the driver's), 32 in the controller
                let now = clock_start_ms + u64::from(tick) * 10;
                let now_ms = now as u32;
                sim.set_us(now * 1000);
                // the step's frames and the answer in one batch
                driver.can().cork();
                let p = driver.step_now(now_ms);
                let f = driver.can().uncork();
                c.steps += 1;
                c.sent += f.sent as u64;
                c.send_failed += (p.send_failed as usize + f.failed) as u64;
                dtc_log.note(&driver.ecu);
                c.records += store(&mut driver, &mut storage);
                // The frames that arrive from now on belong to the next
                // tick: they are received at its time, as on the
                // in-process bus (where the clock is set before the tick's
                // frames), so that lockstep and in-process runs are the same.
                sim.set_us((now + 10) * 1000);
            }
            // diagnostics on the simulated clock (STmin and the ISO-TP
            // timeouts count in ticks)
            driver.send_diag(&mut Poll::default());
            let served = driver.ecu.diag_counters().requests;
            if reset_if_asked(&mut driver, &mut storage, identity, true, &mut c) {
                diag_requests += served;
                resets += 1;
            }
        }
        diag_requests += driver.ecu.diag_counters().requests;
        let (ecu, bus, _) = driver.into_parts();
        (ecu, bus)
    } else {
        let mut driver = EcuDriver::new(ecu, socket, WallClock(start), LoggedLamp::default());
        driver.set_uptime_ms(clock_start_ms);
        // The core keeps an absolute schedule (poll_at): a late wake-up
        // delays one step, never the ones after it.
        while !over(start) {
            let due = start + Duration::from_micros(driver.deadline_us());
            let now = Instant::now();
            // the controller's state as the error frames read so far tell it
            sync_controller(&mut driver);
            driver.can().cork();
            let mut p = driver.poll_step();
            let f = driver.can().uncork();
            // the diagnostic frames one by one, as they fall due (STmin)
            driver.send_diag(&mut p);
            c.received += p.received as u64;
            if p.stepped {
                c.steps += 1;
                c.sent += f.sent as u64;
                c.send_failed += (p.send_failed as usize + f.failed) as u64;
                lateness.record(now.saturating_duration_since(due).as_micros() as u64);
                note_step_time(&driver.ecu, &p, c.steps, &mut longest_step_us);
                dtc_log.note(&driver.ecu);
                c.records += store(&mut driver, &mut storage);
            } else if p.received > 0 {
                // a tester's write (0x2E) is stored off the step too
                c.records += store(&mut driver, &mut storage);
            }
            let served = driver.ecu.diag_counters().requests;
            if reset_if_asked(&mut driver, &mut storage, identity, false, &mut c) {
                diag_requests += served;
                resets += 1;
            }
            // Wake for the next frame, step or diagnostic frame (STmin
            // apart), whichever is first (frames are drained every 500 µs).
            let next = start + Duration::from_micros(driver.next_wake_us());
            std::thread::sleep(next.saturating_duration_since(Instant::now()).min(Duration::from_micros(500)));
        }
        diag_requests += driver.ecu.diag_counters().requests;
        let (ecu, bus, _) = driver.into_parts();
        (ecu, bus)
    };
    Ok(EcuRunReport {
        steps: c.steps,
        received: c.received,
        sent: c.sent,
        send_failed: c.send_failed,
        kernel_drops: bus.kernel_drops(),
        lateness_us: lateness.percentiles(),
        deadline_misses: ecu.deadline_misses(),
        longest_step_us,
        mode: ecu.mode(),
        dtcs: ecu.faults().records.len(),
        socket_calls: bus.socket_calls(),
        wakeups: crate::socket::wakeups() - wakeups_at_start,
        diag_requests,
        resets,
        records_written: c.records,
        secoc: ecu.secoc_status(),
    })
}

/// A DTC's code and failure type byte (`?` for one not in the table).
fn dtc_code(dtc: hev_ecu::faults::Dtc) -> (&'static str, u32) {
    let spec = hev_ecu::diag::DTCS.iter().find(|d| d.dtc == dtc);
    spec.map_or(("?", 0), |d| (d.code, d.number & 0xFF))
}

/// A lockstep ECU's frames before the plant's first tick: the last
/// [`HeldFrames::MAX`] (older ones are stale by the time it comes).
#[derive(Default)]
struct HeldFrames {
    frames: std::collections::VecDeque<<SocketBus as embedded_can::nb::Can>::Frame>,
}

impl HeldFrames {
    /// Frames held, at most: a tick's worth of the plant's and the driver's.
    const MAX: usize = 64;

    /// The next frame off the bus, None if none came; an overrun the
    /// device reports is counted in the controller, as `receive_one` does.
    fn receive(
        &mut self,
        driver: &mut EcuDriver<SocketBus, SimClock, LoggedLamp>,
    ) -> Option<<SocketBus as embedded_can::nb::Can>::Frame> {
        use embedded_can::nb::Can;
        match driver.can().receive() {
            Ok(f) => Some(f),
            Err(nb::Error::Other(e)) if embedded_can::Error::kind(&e) == embedded_can::ErrorKind::Overrun => {
                driver.ecu.report_rx_overrun(1);
                None
            }
            Err(_) => None,
        }
    }

    fn push(&mut self, f: <SocketBus as embedded_can::nb::Can>::Frame) {
        if self.frames.len() == Self::MAX {
            self.frames.pop_front();
        }
        self.frames.push_back(f);
    }
}

/// The tick of a PLANT_Sync (None: another frame).
fn first_tick_in(f: &impl embedded_can::Frame) -> Option<u32> {
    use hev_protocol::messages::PlantSync;
    let embedded_can::Id::Standard(id) = f.id() else { return None };
    let raw = <[u8; 8]>::try_from(f.data()).ok()?;
    (id.as_raw() == PlantSync::ID).then(|| PlantSync::from_bytes(&raw).ok()).flatten().map(|m| m.sync_tick())
}

/// Steps over budget named on stderr, at most.
const STEP_OVERRUNS_NAMED: u32 = 10;

/// Keeps the longest step, and names one over its budget on stderr (the
/// first [`STEP_OVERRUNS_NAMED`]): where a DeadlineMiss DTC came from.
fn note_step_time(ecu: &Ecu, p: &Poll, step: u64, longest_us: &mut u32) {
    *longest_us = (*longest_us).max(p.step_us);
    let budget = ecu.calibration().step_budget_us;
    let misses = ecu.deadline_misses();
    if p.step_us > budget && misses <= STEP_OVERRUNS_NAMED {
        eprintln!(
            "hev ecu: step {step} took {} us, over its {budget} us budget (DeadlineMiss){}",
            p.step_us,
            if misses == STEP_OVERRUNS_NAMED { "; further ones are only counted" } else { "" }
        );
    }
}

/// Names each DTC occurrence on stderr as the step that set it ends, with
/// the wall clock (`at <epoch s>`, the time base of the kernel's frame
/// stamps): so that a long run's DTCs can be laid beside what the bus did
/// then (ci/soak does).
#[derive(Default)]
struct DtcLog {
    /// The occurrence counts last seen, per DTC (at most the fault
    /// memory's capacity: what is not in the memory is dropped).
    seen: Vec<(hev_ecu::faults::Dtc, u16)>,
}

impl DtcLog {
    /// The log of an ECU just booted: the DTCs its fault memory kept from
    /// before this start named once as kept, not as set now.
    fn restored(ecu: &Ecu) -> DtcLog {
        let mut log = DtcLog::default();
        for r in &ecu.faults().records {
            let (code, ftb) = dtc_code(r.dtc);
            eprintln!(
                "hev ecu: DTC {code}-{ftb:02X} {:?} in fault memory from before this start (occurrence {})",
                r.dtc, r.occurrences
            );
            log.seen.push((r.dtc, r.occurrences));
        }
        log
    }

    fn note(&mut self, ecu: &Ecu) {
        for r in &ecu.faults().records {
            let known = self.seen.iter_mut().find(|(d, _)| *d == r.dtc);
            if known.as_ref().is_some_and(|(_, n)| *n == r.occurrences) {
                continue;
            }
            let at_s = hev_sim::closed_loop::epoch_now_us() as f64 / 1e6;
            let (code, ftb) = dtc_code(r.dtc);
            eprintln!("hev ecu: DTC {code}-{ftb:02X} {:?} set (occurrence {}) at {at_s:.3}", r.dtc, r.occurrences);
            match known {
                Some(k) => k.1 = r.occurrences,
                None => self.seen.push((r.dtc, r.occurrences)),
            }
        }
        // a cleared memory starts the counts again
        self.seen.retain(|(d, _)| ecu.faults().records.iter().any(|r| r.dtc == *d));
    }
}
