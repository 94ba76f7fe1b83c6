//! The plant as its own process on a SocketCAN bus, in real time or in
//! lockstep with the ECU, optionally playing the scenario's DRIVER node too.
use std::io::Write;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use embedded_can::{Frame, Id, StandardId};
use hev_plant::VehicleParams;
use hev_plant::runs::RunResult;
use hev_protocol::Message;
use hev_protocol::e2e::{E2eReceiver, E2eSender};
use hev_protocol::messages::*;
use socketcan::{CanFrame, CanSocket, Socket};

use crate::closed_loop::driver_frames;
use crate::plant_node::PlantNode;
use crate::scenario::Scenario;
use crate::{candump, percentiles};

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
    /// Frames sent and received.
    pub frames_sent: u64,
    /// Frames received.
    pub frames_received: u64,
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

fn to_can(m: &Message) -> Option<CanFrame> {
    CanFrame::new(StandardId::new(m.spec().id)?, m.as_bytes())
}

/// Runs the plant on the bus for the scenario's length.
pub fn run(o: PlantHostOptions<'_>) -> Result<PlantRun, String> {
    let sc = o.scenario;
    let socket = CanSocket::open(o.iface).map_err(|e| format!("cannot open CAN interface {}: {e}", o.iface))?;
    match o.timing {
        Timing::Lockstep => socket.set_read_timeout(Duration::from_millis(1)),
        Timing::RealTime => socket.set_nonblocking(true),
    }
    .map_err(|e| format!("{}: {e}", o.iface))?;
    let step_ms = (o.params.solver.step_s * 1000.0).round() as u64;
    if step_ms == 0 || 10 % step_ms != 0 {
        return Err(format!("the plant step must divide 10 ms; solver.step_s is {}", o.params.solver.step_s));
    }
    let mut plant = PlantNode::new(o.params.clone(), sc.initial_soc_pct);
    let mut drv_tx = [E2eSender::new(); 2];
    let mut sync_tx = E2eSender::new();
    let mut ack_rx = E2eReceiver::new(14);
    let mut log = o.log;
    let epoch_us = SystemTime::now().duration_since(UNIX_EPOCH).map(|d| d.as_micros() as u64).unwrap_or(0);
    let start = Instant::now();
    let stamp = |t_sim_ms: u64| match o.timing {
        Timing::Lockstep => t_sim_ms * 1000,
        Timing::RealTime => epoch_us + start.elapsed().as_micros() as u64,
    };
    let total_ms = (sc.duration_s * 1000.0).round() as u64;
    let mut samples = vec![plant.plant.sample()];
    let mut modes = vec![String::from("-")];
    let mut last_mode = String::from("-");
    let (mut sent, mut received, mut misses, mut ack_timeouts) = (0u64, 0u64, 0u64, 0u64);
    let (mut lateness, mut rtt) = (Vec::new(), Vec::new());
    let mut t = 0u64;
    let mut tick: u32 = 0;
    // Takes one frame off the bus into the plant; returns its ID.
    let take = |plant: &mut PlantNode,
                t: u64,
                log: &mut Option<&mut dyn Write>,
                last_mode: &mut String|
     -> Option<(u16, [u8; 8])> {
        let f = match socket.read_frame() {
            Ok(CanFrame::Error(_)) => return Some((0, [0; 8])),
            Ok(f) => f,
            Err(_) => return None,
        };
        let Id::Standard(id) = f.id() else { return Some((0, [0; 8])) };
        let id = id.as_raw();
        if let Some(w) = log.as_deref_mut() {
            let _ = writeln!(w, "{}", candump::format_line(stamp(t), o.iface, id as u32, false, f.data()));
        }
        plant.receive(t, id, f.data());
        let mut raw = [0u8; 8];
        if f.data().len() == 8 {
            raw.copy_from_slice(f.data());
        }
        if id == EcuActuatorCommand::ID
            && f.data().len() == 8
            && let Ok(m) = EcuActuatorCommand::from_bytes(&raw)
        {
            *last_mode = m.cmd_active_mode().name().unwrap_or("?").to_string();
        }
        Some((id, raw))
    };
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
        let mut out: Vec<Message> = if o.drive { driver_frames(sc, t, &mut drv_tx) } else { Vec::new() };
        out.extend(plant.frames_due(t));
        if o.timing == Timing::Lockstep {
            let mut s = PlantSync::new();
            let _ = s.set_sync_tick(tick);
            let _ = s.set_sync_step_ms(10);
            let mut m: Message = s.into();
            m.protect(&mut sync_tx);
            out.push(m);
        }
        for m in &out {
            // The plant reads the driver's frames as the ECU does.
            if m.spec().transmitter == "DRIVER" {
                plant.receive(t, m.spec().id, m.as_bytes());
            }
            let Some(f) = to_can(m) else { continue };
            let mut tries = 0;
            while socket.write_frame(&f).is_err() {
                tries += 1;
                if tries > 100 {
                    return Err(format!("{}: the bus takes no frames", o.iface));
                }
                std::thread::sleep(Duration::from_micros(100));
            }
            sent += 1;
            if let Some(w) = log.as_deref_mut() {
                let _ =
                    writeln!(w, "{}", candump::format_line(stamp(t), o.iface, m.spec().id as u32, false, m.as_bytes()));
            }
        }
        match o.timing {
            Timing::Lockstep => {
                let t_sync = Instant::now();
                let mut acked = false;
                while t_sync.elapsed() < o.ack_timeout {
                    let Some((id, raw)) = take(&mut plant, t, &mut log, &mut last_mode) else { continue };
                    received += 1;
                    if id == EcuSyncAck::ID
                        && let Ok(a) = EcuSyncAck::from_bytes(&raw)
                        && EcuSyncAck::SPEC.e2e.is_some_and(|c| ack_rx.check(c.data_id, a.as_bytes()).is_ok())
                        && a.sync_tick_echo() == tick
                    {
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
                    plant.advance(t).map_err(|e| format!("plant at {t} ms: {e}"))?;
                }
            }
            Timing::RealTime => {
                for _ in 0..(10 / step_ms) {
                    while take(&mut plant, t, &mut log, &mut last_mode).is_some() {
                        received += 1;
                    }
                    t += step_ms;
                    plant.advance(t).map_err(|e| format!("plant at {t} ms: {e}"))?;
                    let deadline = start + Duration::from_millis(t);
                    let now = Instant::now();
                    if !t.is_multiple_of(10) && now < deadline {
                        std::thread::sleep(deadline - now);
                    }
                }
            }
        }
        tick = tick.wrapping_add(1);
        samples.push(plant.plant.sample());
        modes.push(last_mode.clone());
    }
    Ok(PlantRun {
        result: RunResult { samples, plant: plant.plant },
        modes,
        frames_sent: sent,
        frames_received: received,
        lateness_us: percentiles(lateness),
        deadline_misses: misses,
        ack_timeouts,
        round_trip_us: percentiles(rtt),
        wall_s: start.elapsed().as_secs_f64(),
    })
}
