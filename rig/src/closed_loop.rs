//! ECU and plant in one process, over an in-process bus carrying the same
//! encoded frames as vcan0 would, with the scenario as the DRIVER node.
use std::io::Write;

use hev_ecu::{Calibration, Ecu, Mode, faults::FaultMemory};
use hev_plant::runs::RunResult;
use hev_plant::{Sample, VehicleParams};
use hev_protocol::Message;
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::*;

use crate::candump;
use crate::plant_node::PlantNode;
use crate::scenario::Scenario;

/// A closed-loop run.
pub struct ClosedLoop {
    /// Samples every 10 ms and the plant at the end.
    pub result: RunResult,
    /// The ECU's mode at each sample.
    pub modes: Vec<Mode>,
    /// Frames that crossed the bus.
    pub frames: u64,
    /// The ECU at the end.
    pub ecu: Ecu,
    /// Real time: lateness of the 10 ms ticks behind their absolute
    /// deadlines, µs (p50, p99, max); zeros when run as fast as possible.
    pub lateness_us: (u64, u64, u64),
}

/// The DRIVER node's frames due at `t_ms` for a scenario.
pub fn driver_frames(sc: &Scenario, t_ms: u64, tx: &mut [E2eSender; 2]) -> Vec<Message> {
    let mut out = Vec::new();
    if t_ms.is_multiple_of(DriverCommand::SPEC.cycle_time_ms as u64) {
        let mut m = DriverCommand::new();
        let _ = m.set_throttle_pedal_pct(sc.throttle_at(t_ms as f64 / 1000.0) as f32);
        let _ = m.set_mode_request(DriverCommandModeRequest::from_raw(sc.mode_code().unwrap_or(0)));
        let _ = m.set_key_on(DriverCommandKeyOn::On);
        let mut msg: Message = m.into();
        msg.protect(&mut tx[0]);
        out.push(msg);
    }
    if t_ms.is_multiple_of(DriverEnvironment::SPEC.cycle_time_ms as u64) {
        let mut m = DriverEnvironment::new();
        let _ = m.set_road_grade_pct(sc.grade_pct as f32);
        let _ = m.set_wind_speed_mps(sc.wind_speed_mps as f32);
        let mut msg: Message = m.into();
        msg.protect(&mut tx[1]);
        out.push(msg);
    }
    out
}

/// ECU and plant on one in-process bus, advanced one 10 ms tick at a
/// time: the frames of the tick (the plant's, the driver's given by the
/// caller, then the ECU's) reach every node.
pub struct Rig {
    /// The plant node.
    pub plant: PlantNode,
    /// The controller.
    pub ecu: Ecu,
    step_ms: u64,
    t_ms: u64,
}

impl Rig {
    /// A rig at rest; the plant's step must divide 10 ms.
    pub fn new(params: &VehicleParams, initial_soc_pct: f64) -> Result<Self, String> {
        let step_ms = (params.solver.step_s * 1000.0).round() as u64;
        if step_ms == 0 || 10 % step_ms != 0 {
            return Err(format!(
                "closed loop needs a plant step that divides 10 ms; solver.step_s is {}",
                params.solver.step_s
            ));
        }
        Ok(Rig {
            plant: PlantNode::new(params.clone(), initial_soc_pct),
            ecu: Ecu::new(Calibration::default(), FaultMemory::default()),
            step_ms,
            t_ms: 0,
        })
    }

    /// Simulated time.
    pub fn time_ms(&self) -> u64 {
        self.t_ms
    }

    /// One 10 ms tick: the driver's frames and the plant's due ones go on
    /// the bus, the ECU steps, the plant integrates 10 ms. Returns every
    /// frame that crossed the bus, in order.
    pub fn tick(&mut self, driver: Vec<Message>) -> Result<Vec<Message>, String> {
        let t = self.t_ms;
        let mut bus = driver;
        bus.extend(self.plant.frames_due(t));
        for m in &bus {
            let id = m.spec().id;
            self.ecu.receive(t as u32, id, false, m.as_bytes());
            self.plant.receive(t, id, m.as_bytes());
        }
        let out = self.ecu.step(t as u32);
        for m in &out {
            self.plant.receive(t, m.spec().id, m.as_bytes());
        }
        bus.extend(out);
        for _ in 0..(10 / self.step_ms) {
            self.t_ms += self.step_ms;
            self.plant.advance(self.t_ms).map_err(|e| format!("plant at {} ms: {e}", self.t_ms))?;
        }
        Ok(bus)
    }
}

/// Runs a scenario; `log` receives every frame as a candump line. With
/// `realtime` each 10 ms tick starts at its absolute wall-clock deadline.
pub fn run(
    sc: &Scenario,
    params: &VehicleParams,
    mut log: Option<&mut dyn Write>,
    realtime: bool,
) -> Result<ClosedLoop, String> {
    let mut rig = Rig::new(params, sc.initial_soc_pct)?;
    let mut drv_tx = [E2eSender::new(); 2];
    let total_ms = (sc.duration_s * 1000.0).round() as u64;
    let mut samples: Vec<Sample> = vec![rig.plant.plant.sample()];
    let mut modes = vec![rig.ecu.mode()];
    let mut frames = 0u64;
    let start = std::time::Instant::now();
    let mut lateness = Vec::new();
    while rig.time_ms() < total_ms {
        let t = rig.time_ms();
        if realtime {
            let deadline = start + std::time::Duration::from_millis(t);
            if let Some(wait) = deadline.checked_duration_since(std::time::Instant::now()) {
                std::thread::sleep(wait);
            }
            lateness.push(std::time::Instant::now().saturating_duration_since(deadline).as_micros() as u64);
        }
        let bus = rig.tick(driver_frames(sc, t, &mut drv_tx))?;
        if let Some(w) = log.as_deref_mut() {
            for m in &bus {
                let line = candump::format_line(t * 1000, "vcan0", m.spec().id as u32, false, m.as_bytes());
                writeln!(w, "{line}").map_err(|e| format!("trace: {e}"))?;
            }
        }
        frames += bus.len() as u64;
        samples.push(rig.plant.plant.sample());
        modes.push(rig.ecu.mode());
    }
    Ok(ClosedLoop {
        result: RunResult { samples, plant: rig.plant.plant },
        modes,
        frames,
        ecu: rig.ecu,
        lateness_us: crate::percentiles(lateness),
    })
}
