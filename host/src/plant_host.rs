//! The plant as its own process on a SocketCAN bus, in real time or in
//! lockstep with the ECU, optionally playing the scenario's DRIVER node too.
use std::io::Write;
use std::time::{Duration, Instant};

use embedded_can::Frame;
use hev_plant::runs::{CSV_HEADER, Summariser, Summary, write_csv_row};
use hev_plant::{Plant, VehicleParams};
use hev_protocol::Message;
use hev_protocol::e2e::E2eReceiver;
use hev_protocol::messages::*;
use hev_sim::SimError;
use hev_sim::candump;
use hev_sim::driver_model::ScenarioDriver;
use hev_sim::driver_node::DriverNode;
use hev_sim::histogram::MicrosHistogram;
use hev_sim::plant_node::{PlantDriver, PlantNode};
use hev_sim::scenario::Scenario;

use crate::HostError;
use crate::pacing::Pacer;
use crate::slcan_bus::SlcanBus;
use crate::socket::{Accept, SocketBus, Wait};

/// What the plant process needs of its bus beside `embedded_can`: a tick's
/// frames sent as one batch, and counts for its report.
pub trait PlantBus: embedded_can::nb::Can {
    /// Keeps what `transmit` is given, for [`PlantBus::uncork`].
    fn cork(&mut self);
    /// Sends what was kept; false if any of it did not go.
    fn uncork(&mut self) -> bool;
    /// Frames lost on the receive side (the kernel's count), if it knows.
    fn drops(&self) -> u32 {
        0
    }
    /// System calls made on the bus so far.
    fn calls(&self) -> u64;
    /// Lines or frames the link refused or could not read (SLCAN), if any.
    fn link_errors(&self) -> u32 {
        0
    }
    /// Why the link is gone for good (the far end closed it), if it is.
    fn lost(&self) -> Option<String> {
        None
    }
}

impl PlantBus for SocketBus {
    fn cork(&mut self) {
        SocketBus::cork(self);
    }
    fn uncork(&mut self) -> bool {
        SocketBus::uncork(self).failed == 0
    }
    fn drops(&self) -> u32 {
        self.kernel_drops()
    }
    fn calls(&self) -> u64 {
        self.socket_calls()
    }
}

impl PlantBus for SlcanBus {
    fn cork(&mut self) {
        SlcanBus::cork(self);
    }
    fn uncork(&mut self) -> bool {
        SlcanBus::uncork(self)
    }
    fn calls(&self) -> u64 {
        SlcanBus::calls(self)
    }
    fn link_errors(&self) -> u32 {
        self.refused().saturating_add(self.discarded())
    }
    fn lost(&self) -> Option<String> {
        SlcanBus::lost(self).map(str::to_string)
    }
}

/// How the plant keeps time.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Timing {
    /// Wall-clock pacing on absolute deadlines.
    RealTime,
    /// Each 10 ms tick waits for the ECU's answer to PLANT_Sync.
    Lockstep,
}

/// Options of a plant run.
pub struct PlantHostOptions<'a> {
    /// The interface.
    pub iface: &'a str,
    /// The channel the trace's lines name (where a replay goes): the
    /// interface, or for a link that is not one, the bus it stands for.
    pub channel: &'a str,
    /// The run (its initial SOC, length and, if `drive`, the driver's inputs).
    pub scenario: &'a Scenario,
    /// Whether this process also sends the scenario's DRIVER frames.
    pub drive: bool,
    /// Real time or lockstep.
    pub timing: Timing,
    /// The vehicle.
    pub params: &'a VehicleParams,
    /// Where every frame sent and received goes, in candump format.
    pub log: Option<&'a mut dyn Write>,
    /// Where the samples go as CSV, a line every 10 ms as each is taken
    /// (the process keeps no time series: its memory stays flat for hours).
    pub csv: Option<&'a mut dyn Write>,
    /// Lockstep: the trace's time of simulated 0, µs since the epoch (real
    /// time stamps with the wall clock).
    pub t0_us: u64,
    /// Lockstep: how long to wait for the ECU's answer before going on.
    pub ack_timeout: Duration,
    /// SecOC's keys (#31): the plant and the driver node secured with them.
    pub keys: Option<&'a hev_protocol::secured::RigKeys>,
}

/// What a plant run did.
pub struct PlantRun {
    /// The run's figures, taken sample by sample (every 10 ms).
    pub summary: Summary,
    /// What the plant's SecOC saw (None: not secured).
    pub secoc: Option<hev_sim::plant_node::PlantSecOcStats>,
    /// Simulated time reached (a run stopped by a signal ends early), s.
    pub simulated_s: f64,
    /// The modes the ECU's commands carried, each change once, in order.
    pub modes: ModeSequence,
    /// The CSV could not be written (the run went on without it).
    pub csv_error: Option<std::io::Error>,
    /// Frames sent.
    pub frames_sent: u64,
    /// Frames received.
    pub frames_received: u64,
    /// Frames the kernel dropped from the plant's receive queue (SO_RXQ_OVFL).
    pub kernel_drops: u32,
    /// Real time: lateness of the 10 ms ticks behind their deadlines, µs (p50, p99, max).
    pub lateness_us: (u64, u64, u64),
    /// Real time: ticks more than one tick late.
    pub deadline_misses: u64,
    /// Lockstep: ticks the ECU did not answer in time.
    pub ack_timeouts: u64,
    /// Lockstep: PLANT_Sync to ECU_SyncAck, µs (p50, p99, max).
    pub round_trip_us: (u64, u64, u64),
    /// Wall time of the run.
    pub wall_s: f64,
    /// System calls on the socket over the run (reads and sends).
    pub socket_calls: u64,
    /// Times the process blocked and was woken over the run.
    pub wakeups: u64,
    /// Ticks run.
    pub ticks: u64,
    /// Lines or frames the link refused or could not read (SLCAN).
    pub link_errors: u32,
    /// Real time: the link lost mid-run (the far end gone), and what the
    /// plant did then; the run goes on to its end without the ECU.
    pub link_lost: Option<LinkLoss>,
    /// Each time the ECU's commands stopped long enough for the plant's
    /// safe defaults to come on (the first [`Silence::MAX_KEPT`]).
    pub silences: Vec<Silence>,
}

/// The ECU's commands stopped and the plant's command timeout put its safe
/// defaults in force: when, and when the commands came back.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Silence {
    /// The last ECU_ActuatorCommand before, ms (None: none had come).
    pub last_command_ms: Option<u64>,
    /// The first solver step with the safe defaults in force, ms.
    pub safe_defaults_ms: u64,
    /// The first command after, ms (None: not by the end of the run).
    pub back_ms: Option<u64>,
}

impl Silence {
    /// Silences kept: a run's first ones (the rest are not told apart).
    pub const MAX_KEPT: usize = 100;
}

/// A link lost in a real-time run: when, why, and when the plant's safe
/// defaults took over (its command timeout after the ECU's last command).
#[derive(Clone, Debug, PartialEq)]
pub struct LinkLoss {
    /// Simulated time the loss was seen, ms.
    pub at_ms: u64,
    /// Why (the stream's error).
    pub why: String,
    /// The last ECU_ActuatorCommand taken, ms (None: none ever came).
    pub last_command_ms: Option<u64>,
    /// The first solver step with the safe defaults in force after the
    /// loss, ms (None: not by the end of the run).
    pub safe_defaults_ms: Option<u64>,
}

/// The modes of a run in the order they came, each change once: at most
/// [`ModeSequence::MAX_CHANGES`] of them kept, the rest counted.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModeSequence {
    /// The modes, the first at t = 0 (`-` before the ECU's first command).
    pub names: Vec<String>,
    /// Changes after the last one kept.
    pub more: u64,
}

impl ModeSequence {
    /// Changes kept (a day of UDDS changes mode about 40,000 times).
    pub const MAX_CHANGES: usize = 1_000;

    /// Notes the mode of the next sample.
    pub fn note(&mut self, mode: &str) {
        if self.names.last().is_some_and(|m| m == mode) {
            return;
        }
        if self.names.len() < Self::MAX_CHANGES {
            self.names.push(mode.to_string());
        } else {
            self.more += 1;
        }
    }

    /// The sequence as the summary prints it: `a > b > c`, and how many
    /// more changes came after the last one kept.
    pub fn joined(&self) -> String {
        let s = self.names.join(" > ");
        if self.more == 0 { s } else { format!("{s} > ... ({} more changes)", self.more) }
    }
}

/// What the plant host checks of the ECU's lockstep answers (the node
/// itself keeps what it applied: the commanded mode, when the last command
/// came, which a forged or replayed frame never touches).
struct Seen {
    ack_rx: E2eReceiver,
}

impl Seen {
    /// Notes an ECU frame; true if it is the ECU_SyncAck for `tick`.
    fn note(&mut self, id: u16, data: &[u8], tick: u32) -> bool {
        let Ok(raw) = <[u8; 8]>::try_from(data) else { return false };
        id == EcuSyncAck::ID
            && EcuSyncAck::from_bytes(&raw).is_ok_and(|a| {
                EcuSyncAck::SPEC.e2e.is_some_and(|c| self.ack_rx.check(c.data_id, a.as_bytes()).is_ok())
                    && a.sync_tick_echo() == tick
            })
    }
}

/// The plant process between ticks: its node on the bus, the scenario's
/// DRIVER node, the lockstep sync, the trace and the counts.
struct Host<'a, B: PlantBus> {
    o: PlantHostOptions<'a>,
    plant: PlantDriver<B>,
    driver: DriverNode,
    scenario_driver: ScenarioDriver,
    seen: Seen,
    /// The trace (`o.log`), if asked for.
    capture: Option<candump::Capture<&'a mut dyn Write>>,
    epoch_us: u64,
    start: Instant,
    step_ms: u64,
    sent: u64,
    received: u64,
    /// The ECU's silences seen so far.
    silences: Vec<Silence>,
}

impl<B: PlantBus> Host<'_, B> {
    /// The trace's time for a frame at simulated `t_sim_ms`: t0 plus
    /// simulated time in lockstep, the wall clock in real time (the
    /// capture keeps a tick's frames in order, 1 µs apart).
    fn time_us(&self, t_sim_ms: u64) -> u64 {
        match self.o.timing {
            Timing::Lockstep => self.o.t0_us + t_sim_ms * 1000,
            Timing::RealTime => self.epoch_us + self.start.elapsed().as_micros() as u64,
        }
    }

    /// Tick `tick`'s frames at `t_ms`: the driver's (if it drives), the
    /// plant's due ones, and in lockstep PLANT_Sync.
    fn send_tick(&mut self, t_ms: u64, tick: u32) -> Result<(), HostError> {
        let mut out: Vec<Message> = Vec::new();
        if self.o.drive {
            let speed_mps = self.plant.node.plant.vehicle_speed_mps();
            let inputs = self.scenario_driver.inputs(t_ms as f64 / 1000.0, speed_mps);
            out.extend(self.driver.frames_due(t_ms, &inputs));
        }
        out.extend(self.plant.node.frames_due(t_ms));
        if self.o.timing == Timing::Lockstep {
            out.push(self.plant.node.sync_message(tick));
        }
        // One batch: one system call and one wake-up of the ECU (the send
        // retries a full queue 100 × 100 µs). The trace is written after it
        // went, while the ECU works on it.
        self.plant.can().cork();
        for m in &out {
            // the plant reads the driver's frames as the ECU does
            if m.spec().transmitter == "DRIVER" {
                self.plant.node.receive(t_ms, m.spec().id, m.as_bytes());
            }
            self.plant.transmit(m);
        }
        if !self.plant.can().uncork() {
            return Err(match self.plant.can().lost() {
                Some(why) => HostError::LinkLost { iface: self.o.iface.to_string(), t_ms, why },
                None => HostError::BusStuck { iface: self.o.iface.to_string() },
            });
        }
        for m in &out {
            self.sent += 1;
            let t = self.time_us(t_ms);
            if let Some(c) = self.capture.as_mut() {
                let _ = c.frame(t, m.spec().id as u32, false, m.as_bytes());
            }
        }
        Ok(())
    }

    /// Takes one frame into the plant, traces it; Some(true) if it is the
    /// ECU's answer to `tick`, None if nothing was waiting.
    fn take(&mut self, t_ms: u64, tick: u32) -> Option<bool> {
        let f = self.plant.receive_one(t_ms)?;
        self.received += 1;
        let t = self.time_us(t_ms);
        if let Some(c) = self.capture.as_mut() {
            let _ = c.embedded(t, &f);
        }
        let embedded_can::Id::Standard(id) = f.id() else { return Some(false) };
        // the driver node takes the ECU's freshness sync
        self.driver.receive(id.as_raw(), f.data());
        Some(self.seen.note(id.as_raw(), f.data(), tick))
    }

    /// Integrates one solver step to `t_ms`.
    fn advance(&mut self, t_ms: u64) -> Result<(), HostError> {
        self.plant.advance(t_ms).map_err(|e| SimError::Plant { t_ms, source: e })?;
        note_silence(&mut self.silences, self.plant.node.safe_defaults, self.plant.node.last_command_ms(), t_ms);
        Ok(())
    }
}

/// Runs the plant on the SocketCAN interface `o.iface` for the scenario's length.
pub fn run(o: PlantHostOptions<'_>) -> Result<PlantRun, HostError> {
    let wait = match o.timing {
        Timing::Lockstep => Wait::Timeout(Duration::from_millis(1)),
        Timing::RealTime => Wait::NonBlocking,
    };
    // The plant reads what the DBC addresses to it; its trace also records
    // the driver's commands when another node drives.
    let socket = SocketBus::open(o.iface, Accept::NodeAnd("PLANT", &[DriverCommand::ID]), wait)?;
    run_on(o, socket)
}

/// Runs the plant on `bus` for the scenario's length (reads on it wait at
/// most a millisecond in lockstep, not at all in real time).
pub fn run_on<B: PlantBus>(mut o: PlantHostOptions<'_>, bus: B) -> Result<PlantRun, HostError> {
    let step_ms = (o.params.solver.step_s * 1000.0).round() as u64;
    if step_ms == 0 || 10 % step_ms != 0 {
        return Err(SimError::Step { step_s: o.params.solver.step_s }.into());
    }
    let mut plant = PlantDriver::new(PlantNode::new(o.params.clone(), o.scenario.initial_soc_pct), bus);
    let mut driver = DriverNode::new();
    if let Some(k) = o.keys {
        plant.node.secure(k, None);
        driver.secure(k, None);
    }
    let mut h = Host {
        plant,
        driver,
        scenario_driver: ScenarioDriver::new(o.scenario, o.params),
        seen: Seen { ack_rx: E2eReceiver::new(14) },
        capture: o.log.take().map(|w| candump::Capture::new(w, o.channel)),
        epoch_us: hev_sim::closed_loop::epoch_now_us(),
        start: Instant::now(),
        step_ms,
        sent: 0,
        received: 0,
        silences: Vec::new(),
        o,
    };
    let total_ms = (h.o.scenario.duration_s * 1000.0).round() as u64;
    let wakeups_at_start = crate::socket::wakeups();
    let mut csv = h.o.csv.take().map(|w| SampleCsv { w, error: None });
    if let Some(c) = csv.as_mut() {
        c.header();
    }
    let mut summary = Summariser::new((total_ms / 10) as usize + 1);
    let mut modes = ModeSequence::default();
    let mut take_sample = |plant: &Plant, mode: &str| {
        let s = plant.sample();
        summary.push(&s);
        modes.note(mode);
        if let Some(c) = csv.as_mut() {
            c.row(&s);
        }
    };
    take_sample(&h.plant.node.plant, "-");
    let mut ack_timeouts = 0u64;
    let mut rtt = MicrosHistogram::default();
    let mut pacer = Pacer::starting_at(h.start, Duration::from_millis(10));
    let mut t = 0u64;
    let mut tick: u32 = 0;
    let mut lost: Option<LinkLoss> = None;
    while t < total_ms && !crate::stop_requested() {
        if h.o.timing == Timing::RealTime {
            pacer.wait_until(Duration::from_millis(t));
        }
        match (h.o.timing, lost.is_some()) {
            // Real time without the link: the plant runs on alone, on
            // whatever the ECU last commanded until its command timeout
            // puts the safe defaults in force.
            (Timing::RealTime, true) => {}
            (Timing::RealTime, false) => match h.send_tick(t, tick) {
                Ok(()) => {}
                Err(HostError::LinkLost { why, .. }) => {
                    lost = Some(LinkLoss::new(t, why, h.plant.node.last_command_ms()))
                }
                Err(e) => return Err(e),
            },
            (Timing::Lockstep, _) => h.send_tick(t, tick)?,
        }
        match h.o.timing {
            Timing::Lockstep => {
                match lockstep_wait(&mut h, t, tick) {
                    Some(us) => rtt.record(us),
                    None => ack_timeouts += 1,
                }
                if let Some(why) = h.plant.can().lost() {
                    return Err(HostError::LinkLost { iface: h.o.iface.to_string(), t_ms: t, why });
                }
                for _ in 0..(10 / step_ms) {
                    t += step_ms;
                    h.advance(t)?;
                }
            }
            Timing::RealTime => {
                t = realtime_steps(&mut h, t, tick, lost.as_mut())?;
                if lost.is_none()
                    && let Some(why) = h.plant.can().lost()
                {
                    lost = Some(LinkLoss::new(t, why, h.plant.node.last_command_ms()));
                }
            }
        }
        tick = tick.wrapping_add(1);
        let mode = h.plant.node.applied_mode().map_or("-", |m| m.name().unwrap_or("?"));
        take_sample(&h.plant.node.plant, mode);
    }
    let csv_error = csv.and_then(SampleCsv::finish);
    let kernel_drops = h.plant.can().drops();
    let socket_calls = h.plant.can().calls();
    let link_errors = h.plant.can().link_errors();
    Ok(PlantRun {
        simulated_s: summary.last().map_or(0.0, |s| s.time_s),
        summary: summary.finish(&h.plant.node.plant),
        secoc: h.plant.node.secoc_stats(),
        modes,
        csv_error,
        frames_sent: h.sent,
        frames_received: h.received,
        kernel_drops,
        lateness_us: pacer.lateness_us(),
        deadline_misses: pacer.misses,
        ack_timeouts,
        round_trip_us: rtt.percentiles(),
        wall_s: h.start.elapsed().as_secs_f64(),
        socket_calls,
        wakeups: crate::socket::wakeups() - wakeups_at_start,
        ticks: tick as u64,
        link_errors,
        link_lost: lost,
        silences: h.silences,
    })
}

/// Notes, after the solver step to `t_ms`, whether the plant's safe defaults
/// have come on after a command (a new silence) or a command has ended one.
fn note_silence(silences: &mut Vec<Silence>, safe_defaults: bool, last_command_ms: Option<u64>, t_ms: u64) {
    let open = silences.last().is_some_and(|s| s.back_ms.is_none());
    if open {
        if let Some(s) = silences.last_mut()
            && let Some(c) = last_command_ms
            && s.last_command_ms.is_none_or(|before| c > before)
        {
            s.back_ms = Some(c);
        }
    } else if safe_defaults && last_command_ms.is_some() && silences.len() < Silence::MAX_KEPT {
        silences.push(Silence { last_command_ms, safe_defaults_ms: t_ms, back_ms: None });
    }
}

/// The CSV as it is written, and its first error (after which no more is
/// written: the run goes on, and the caller reports it).
struct SampleCsv<'a> {
    w: &'a mut dyn Write,
    error: Option<std::io::Error>,
}

impl SampleCsv<'_> {
    fn header(&mut self) {
        if self.error.is_none()
            && let Err(e) = writeln!(self.w, "{CSV_HEADER}")
        {
            self.error = Some(e);
        }
    }

    fn row(&mut self, s: &hev_plant::Sample) {
        if self.error.is_none()
            && let Err(e) = write_csv_row(self.w, s)
        {
            self.error = Some(e);
        }
    }

    /// Flushes what is buffered; the first error, if any.
    fn finish(mut self) -> Option<std::io::Error> {
        if self.error.is_none()
            && let Err(e) = self.w.flush()
        {
            self.error = Some(e);
        }
        self.error
    }
}

impl LinkLoss {
    /// The link seen lost at `t_ms`, for `why`.
    fn new(t_ms: u64, why: String, last_command_ms: Option<u64>) -> LinkLoss {
        LinkLoss { at_ms: t_ms, why, last_command_ms, safe_defaults_ms: None }
    }
}

/// Sleeps until `t_ms` after `start` (the solver steps inside a tick).
fn sleep_until(start: Instant, t_ms: u64) {
    let deadline = start + Duration::from_millis(t_ms);
    if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
        std::thread::sleep(wait);
    }
}

/// Lockstep: takes frames until the ECU answers `tick` or the ack timeout
/// passes; returns the round trip in µs if it answered.
fn lockstep_wait<B: PlantBus>(h: &mut Host<'_, B>, t_ms: u64, tick: u32) -> Option<u64> {
    let t_sync = Instant::now();
    while t_sync.elapsed() < h.o.ack_timeout && h.plant.can().lost().is_none() {
        if h.take(t_ms, tick) == Some(true) {
            return Some(t_sync.elapsed().as_micros() as u64);
        }
    }
    None
}

/// Real time: the tick's solver steps, each on its own deadline, taking
/// what arrived before each (nothing once the link is `lost`, where the
/// first step with the safe defaults in force is noted); returns the new
/// simulated time.
fn realtime_steps<B: PlantBus>(
    h: &mut Host<'_, B>,
    mut t: u64,
    tick: u32,
    mut lost: Option<&mut LinkLoss>,
) -> Result<u64, HostError> {
    for _ in 0..(10 / h.step_ms) {
        if lost.is_none() {
            while h.take(t, tick).is_some() {}
        }
        t += h.step_ms;
        h.advance(t)?;
        if let Some(l) = lost.as_deref_mut()
            && l.safe_defaults_ms.is_none()
            && h.plant.node.safe_defaults
        {
            l.safe_defaults_ms = Some(t);
        }
        if !t.is_multiple_of(10) {
            sleep_until(h.start, t);
        }
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::{Silence, note_silence};

    #[test]
    fn a_silence_opens_when_the_safe_defaults_come_after_a_command_and_closes_at_the_next_command() {
        let mut s = Vec::new();
        // the safe defaults from the start, before any command: no silence
        note_silence(&mut s, true, None, 10);
        assert!(s.is_empty());
        // commands come; then stop at 1,000 ms and the timeout applies at 1,101
        note_silence(&mut s, false, Some(500), 510);
        note_silence(&mut s, false, Some(1_000), 1_100);
        assert!(s.is_empty());
        note_silence(&mut s, true, Some(1_000), 1_101);
        note_silence(&mut s, true, Some(1_000), 1_500);
        assert_eq!(s, [Silence { last_command_ms: Some(1_000), safe_defaults_ms: 1_101, back_ms: None }]);
        // the next command ends it, whatever the flag says at that step
        note_silence(&mut s, true, Some(1_800), 1_801);
        assert_eq!(s[0].back_ms, Some(1_800));
        note_silence(&mut s, false, Some(1_810), 1_811);
        assert_eq!(s.len(), 1, "closed: one silence");
        // a second one
        note_silence(&mut s, true, Some(2_000), 2_101);
        assert_eq!(s.len(), 2);
        // at most MAX_KEPT
        for k in 0..2 * Silence::MAX_KEPT as u64 {
            let t = 10_000 + 1_000 * k;
            note_silence(&mut s, false, Some(t), t);
            note_silence(&mut s, true, Some(t), t + 101);
        }
        assert_eq!(s.len(), Silence::MAX_KEPT);
    }
}
