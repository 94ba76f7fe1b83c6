//! The plant as its own process on a SocketCAN bus, in real time or in
//! lockstep with the ECU, optionally playing the scenario's DRIVER node too.
use std::io::Write;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use embedded_can::Frame;
use hev_plant::VehicleParams;
use hev_plant::runs::RunResult;
use hev_protocol::Message;
use hev_protocol::e2e::{E2eReceiver, E2eSender};
use hev_protocol::messages::*;
use hev_sim::candump;
use hev_sim::driver_node::{DriverInputs, DriverNode};
use hev_sim::plant_node::{PlantDriver, PlantNode};
use hev_sim::scenario::Scenario;
use hev_sim::{SimError, percentiles};

use crate::HostError;
use crate::socket::{Accept, SocketBus, Wait};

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
    /// Lockstep: how long to wait for the ECU's answer before going on.
    pub ack_timeout: Duration,
}

/// What a plant run did.
pub struct PlantRun {
    /// Samples every 10 ms and the plant at the end.
    pub result: RunResult,
    /// The mode the ECU's commands carried at each sample.
    pub modes: Vec<String>,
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
}

/// The plant's state between frames: what it saw of the ECU.
struct Seen {
    last_mode: String,
    ack_rx: E2eReceiver,
}

impl Seen {
    /// Notes an ECU frame; true if it is the ECU_SyncAck for `tick`.
    fn note(&mut self, id: u16, data: &[u8], tick: u32) -> bool {
        let Ok(raw) = <[u8; 8]>::try_from(data) else { return false };
        match id {
            EcuActuatorCommand::ID => {
                if let Ok(m) = EcuActuatorCommand::from_bytes(&raw) {
                    self.last_mode = m.cmd_active_mode().name().unwrap_or("?").to_string();
                }
                false
            }
            EcuSyncAck::ID => EcuSyncAck::from_bytes(&raw).is_ok_and(|a| {
                EcuSyncAck::SPEC.e2e.is_some_and(|c| self.ack_rx.check(c.data_id, a.as_bytes()).is_ok())
                    && a.sync_tick_echo() == tick
            }),
            _ => false,
        }
    }
}

/// Sends a message, retrying while the transmit queue is full (100 × 100 µs).
fn send(plant: &mut PlantDriver<SocketBus>, m: &Message, iface: &str) -> Result<(), HostError> {
    for _ in 0..100 {
        if plant.transmit(m) {
            return Ok(());
        }
        std::thread::sleep(Duration::from_micros(100));
    }
    Err(HostError::BusStuck { iface: iface.to_string() })
}

/// Runs the plant on the bus for the scenario's length.
pub fn run(o: PlantHostOptions<'_>) -> Result<PlantRun, HostError> {
    let sc = o.scenario;
    let wait = match o.timing {
        Timing::Lockstep => Wait::Timeout(Duration::from_millis(1)),
        Timing::RealTime => Wait::NonBlocking,
    };
    // The plant reads what the DBC addresses to it; its trace also records
    // the driver's commands when another node drives.
    let socket = SocketBus::open(o.iface, Accept::NodeAnd("PLANT", &[DriverCommand::ID]), wait)?;
    let step_ms = (o.params.solver.step_s * 1000.0).round() as u64;
    if step_ms == 0 || 10 % step_ms != 0 {
        return Err(SimError::Step { step_s: o.params.solver.step_s }.into());
    }
    let mut plant = PlantDriver::new(PlantNode::new(o.params.clone(), sc.initial_soc_pct), socket);
    let mut driver = DriverNode::new();
    let mut sync_tx = E2eSender::new();
    let mut seen = Seen { last_mode: String::from("-"), ack_rx: E2eReceiver::new(14) };
    let mut log = o.log;
    let epoch_us = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0);
    let start = Instant::now();
    let stamp = |t_sim_ms: u64| match o.timing {
        Timing::Lockstep => t_sim_ms * 1000,
        Timing::RealTime => epoch_us + start.elapsed().as_micros() as u64,
    };
    let total_ms = (sc.duration_s * 1000.0).round() as u64;
    let mut samples = vec![plant.node.plant.sample()];
    let mut modes = vec![String::from("-")];
    let (mut sent, mut received, mut misses, mut ack_timeouts) = (0u64, 0u64, 0u64, 0u64);
    let (mut lateness, mut rtt) = (Vec::new(), Vec::new());
    let mut t = 0u64;
    let mut tick: u32 = 0;
    while t < total_ms {
        if o.timing == Timing::RealTime {
            let deadline = start + Duration::from_millis(t);
            let now = Instant::now();
            if now < deadline {
                std::thread::sleep(deadline - now);
            }
            let late = Instant::now().saturating_duration_since(deadline).as_micros() as u64;
            if late > 10_000 {
                misses += 1;
            }
            lateness.push(late);
        }
        let mut out: Vec<Message> = Vec::new();
        if o.drive {
            out.extend(driver.frames_due(t, &DriverInputs::from_scenario(sc, t as f64 / 1000.0)));
        }
        out.extend(plant.node.frames_due(t));
        if o.timing == Timing::Lockstep {
            let mut s = PlantSync::new();
            s.set_sync_tick_saturating(tick).set_sync_step_ms_saturating(10);
            let mut m: Message = s.into();
            m.protect(&mut sync_tx);
            out.push(m);
        }
        for m in &out {
            // The plant reads the driver's frames as the ECU does.
            if m.spec().transmitter == "DRIVER" {
                plant.node.receive(t, m.spec().id, m.as_bytes());
            }
            send(&mut plant, m, o.iface)?;
            sent += 1;
            if let Some(w) = log.as_deref_mut() {
                let _ =
                    writeln!(w, "{}", candump::format_line(stamp(t), o.iface, m.spec().id as u32, false, m.as_bytes()));
            }
        }
        let mut take = |plant: &mut PlantDriver<SocketBus>, log: &mut Option<&mut dyn Write>, t: u64| -> Option<bool> {
            let f = plant.receive_one(t)?;
            if let Some(w) = log.as_deref_mut() {
                let _ = writeln!(w, "{}", candump::format_frame(stamp(t), o.iface, &f));
            }
            let embedded_can::Id::Standard(id) = f.id() else { return Some(false) };
            Some(seen.note(id.as_raw(), f.data(), tick))
        };
        match o.timing {
            Timing::Lockstep => {
                let t_sync = Instant::now();
                let mut acked = false;
                while t_sync.elapsed() < o.ack_timeout {
                    let Some(is_ack) = take(&mut plant, &mut log, t) else { continue };
                    received += 1;
                    if is_ack {
                        acked = true;
                        break;
                    }
                }
                if acked {
                    rtt.push(t_sync.elapsed().as_micros() as u64);
                } else {
                    ack_timeouts += 1;
                }
                for _ in 0..(10 / step_ms) {
                    t += step_ms;
                    plant.advance(t).map_err(|e| SimError::Plant { t_ms: t, source: e })?;
                }
            }
            Timing::RealTime => {
                for _ in 0..(10 / step_ms) {
                    while take(&mut plant, &mut log, t).is_some() {
                        received += 1;
                    }
                    t += step_ms;
                    plant.advance(t).map_err(|e| SimError::Plant { t_ms: t, source: e })?;
                    let deadline = start + Duration::from_millis(t);
                    let now = Instant::now();
                    if !t.is_multiple_of(10) && now < deadline {
                        std::thread::sleep(deadline - now);
                    }
                }
            }
        }
        tick = tick.wrapping_add(1);
        samples.push(plant.node.plant.sample());
        modes.push(seen.last_mode.clone());
    }
    let kernel_drops = plant.can().kernel_drops();
    Ok(PlantRun {
        result: RunResult { samples, plant: plant.node.plant },
        modes,
        frames_sent: sent,
        frames_received: received,
        kernel_drops,
        lateness_us: percentiles(lateness),
        deadline_misses: misses,
        ack_timeouts,
        round_trip_us: percentiles(rtt),
        wall_s: start.elapsed().as_secs_f64(),
    })
}
