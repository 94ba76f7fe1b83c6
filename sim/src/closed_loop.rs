//! ECU and plant in one process on the in-process bus: the ECU core on its
//! own driver ([`EcuDriver`], as on a chip), the plant on its
//! [`PlantDriver`], the DRIVER node fed by a scenario, all over ports of
//! one [`Loopback`] bus carrying the same encoded, E2E-protected frames as
//! vcan0 would.
use std::cell::Cell;
use std::io::Write;
use std::rc::Rc;

use embedded_can::nb::Can;
use hev_ecu::driver::{CanController, Clock, EcuDriver};
use hev_ecu::storage::{self, Block, RamStorage};
use hev_ecu::{CALIBRATION_VERSION, Calibration, Ecu, Mode, faults::FaultMemory};
use hev_plant::runs::RunResult;
use hev_plant::{Sample, VehicleParams};

use crate::SimError;
use crate::bus::{BusFrame, Loopback, Port};
use crate::candump;
use crate::driver_model::ScenarioDriver;
use crate::driver_node::{DriverInputs, DriverNode};
use crate::pacing::Pacer;
use crate::plant_node::{PlantDriver, PlantNode};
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

/// Simulated time, shared by the nodes of one process (microseconds).
#[derive(Clone, Default)]
pub struct SimClock(Rc<Cell<u64>>);

impl SimClock {
    /// Sets the time.
    pub fn set_us(&self, t_us: u64) {
        self.0.set(t_us);
    }
}

impl Clock for SimClock {
    fn now_us(&mut self) -> u64 {
        self.0.get()
    }
}

/// The malfunction lamp of a simulated ECU: remembers its state.
#[derive(Clone, Copy, Debug, Default)]
pub struct Lamp {
    /// Lit.
    pub on: bool,
}

impl embedded_hal::digital::ErrorType for Lamp {
    type Error = core::convert::Infallible;
}

impl embedded_hal::digital::OutputPin for Lamp {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        self.on = false;
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        self.on = true;
        Ok(())
    }
}

/// Frames each port of the rig's bus can queue (a tick carries about 12).
const PORT_QUEUE: usize = 1024;

/// ECU and plant on one in-process bus, advanced one 10 ms tick at a time.
/// In each tick the DRIVER node's due frames go on the bus first (or the
/// frames other nodes on [`Rig::port`] sent since the last tick), then the
/// plant's, then the ECU's; every node sees them in that order.
///
/// The ECU's end of the bus is `E`: a plain [`Port`], or one wrapped (e.g.
/// in a [`crate::bus::FaultInjector`]) by [`Rig::with_ecu_bus`].
pub struct Rig<E: Can<Frame = BusFrame> + CanController = Port> {
    bus: Loopback,
    clock: SimClock,
    /// The controller on its driver.
    pub ecu: EcuDriver<E, SimClock, Lamp>,
    /// The plant node on its driver.
    pub plant: PlantDriver<Port>,
    driver: DriverNode,
    driver_port: Port,
    step_ms: u64,
    t_ms: u64,
    /// The last tick's frames (kept, so that a tick does not allocate).
    frames: Vec<BusFrame>,
    /// Whether the plant sends PLANT_Sync after its frames, as a lockstep
    /// plant process does (the ECU then answers with ECU_SyncAck).
    handshake: bool,
    /// The ECU's records (calibration, fault memory, diagnostic record),
    /// as its flash keeps them: what a reset (a tester's 0x11) restores.
    pub storage: RamStorage,
    /// Resets the ECU carried out (a tester's 0x11).
    pub resets: u32,
}

impl Rig {
    /// A rig at rest; the plant's step must divide 10 ms.
    pub fn new(params: &VehicleParams, initial_soc_pct: f64) -> Result<Self, SimError> {
        Rig::with_ecu_bus(params, initial_soc_pct, |p| p)
    }
}

impl<E: Can<Frame = BusFrame> + CanController> Rig<E> {
    /// A rig whose ECU sees the bus through `wrap` (a fault injector, a
    /// recorder); everything else as [`Rig::new`].
    pub fn with_ecu_bus(
        params: &VehicleParams,
        initial_soc_pct: f64,
        wrap: impl FnOnce(Port) -> E,
    ) -> Result<Self, SimError> {
        Rig::with_calibration(params, initial_soc_pct, Calibration::default(), wrap)
    }

    /// As [`Rig::with_ecu_bus`], with the ECU flashed with `cal` (refused
    /// for the defaults if implausible, as the firmware does).
    pub fn with_calibration(
        params: &VehicleParams,
        initial_soc_pct: f64,
        cal: Calibration,
        wrap: impl FnOnce(Port) -> E,
    ) -> Result<Self, SimError> {
        let step_ms = (params.solver.step_s * 1000.0).round() as u64;
        if step_ms == 0 || 10 % step_ms != 0 {
            return Err(SimError::Step { step_s: params.solver.step_s });
        }
        let bus = Loopback::new(PORT_QUEUE);
        bus.tap(true);
        let clock = SimClock::default();
        let ecu = Ecu::new(cal, FaultMemory::default());
        // flashed with the calibration in use: a reset finds it
        let mut records = RamStorage::default();
        storage::store(&mut records, Block::Calibration, CALIBRATION_VERSION, ecu.calibration())
            .map_err(|e| SimError::Records(format!("{e:?}")))?;
        let ecu = EcuDriver::new(ecu, wrap(bus.port()), clock.clone(), Lamp::default());
        let plant = PlantDriver::new(PlantNode::new(params.clone(), initial_soc_pct), bus.port());
        let driver_port = bus.port();
        Ok(Rig {
            bus,
            clock,
            ecu,
            plant,
            driver: DriverNode::new(),
            driver_port,
            step_ms,
            t_ms: 0,
            frames: Vec::new(),
            handshake: false,
            storage: records,
            resets: 0,
        })
    }

    /// Secures the rig's frames with SecOC (#31): the keys written to the
    /// ECU's records (as a provisioning tool writes them) and the ECU
    /// restarted from them, as after a reset; the plant and the driver node
    /// keyed. Before the first tick: the ECU's first step sends the sync.
    pub fn secure(&mut self, keys: &hev_protocol::secured::RigKeys) -> Result<(), SimError> {
        use hev_ecu::secure::{SECOC_RECORD_VERSION, SecOcRecord};
        storage::store(&mut self.storage, Block::SecOc, SECOC_RECORD_VERSION, &SecOcRecord::new(keys, 0))
            .map_err(|e| SimError::Records(format!("{e:?}")))?;
        self.ecu.restart(Ecu::from_storage(&mut self.storage, self.t_ms as u32));
        self.plant.node.secure(keys, None);
        self.driver.secure(keys, None);
        Ok(())
    }

    /// The ECU made again from its records, as at power-up (a reset, a
    /// power cycle): what a tester's 0x11 does.
    pub fn reset_ecu(&mut self) {
        self.ecu.restart(Ecu::from_storage(&mut self.storage, self.t_ms as u32));
        self.resets += 1;
    }

    /// The DRIVER node (its SecOC counts).
    pub fn driver_node(&self) -> &DriverNode {
        &self.driver
    }

    /// Another node's end of the rig's bus (a console, a restbus).
    pub fn port(&self) -> Port {
        self.bus.port()
    }

    /// Puts the lockstep handshake on the rig's bus, as `hev plant
    /// --lockstep` and `hev ecu --lockstep` put it on vcan0: PLANT_Sync after
    /// the plant's frames of each tick, ECU_SyncAck after the ECU's. The bus
    /// then carries what the two processes' bus carries, frame for frame.
    pub fn set_handshake(&mut self, on: bool) {
        self.handshake = on;
    }

    /// Simulated time.
    pub fn time_ms(&self) -> u64 {
        self.t_ms
    }

    /// One 10 ms tick: the DRIVER node's frames for `driver` (None: another
    /// node drives), the plant's due frames, the ECU's poll and step, the
    /// plant takes what arrived and integrates 10 ms. Returns every frame
    /// that crossed the bus in the tick, in order.
    pub fn tick(&mut self, driver: Option<&DriverInputs>) -> Result<&[BusFrame], SimError> {
        let t = self.t_ms;
        self.clock.set_us(t * 1000);
        if let Some(inputs) = driver {
            for m in self.driver.frames_due(t, inputs) {
                if let Some(f) = hev_protocol::to_frame::<BusFrame>(&m) {
                    let _ = self.driver_port.transmit(&f); // the rig's queues are sized for a tick
                }
            }
        }
        // the scenario's driver reads nothing but the ECU's freshness sync
        while let Ok(f) = self.driver_port.receive() {
            if let embedded_can::Id::Standard(id) = embedded_can::Frame::id(&f) {
                self.driver.receive(id.as_raw(), embedded_can::Frame::data(&f));
            }
        }
        self.plant.transmit_due(t);
        if self.handshake {
            let sync = self.plant.node.sync_message((t / 10) as u32);
            self.plant.transmit(&sync);
        }
        // the controller's state from the bus's error counters, then its poll
        self.ecu.sync_controller_state();
        self.ecu.poll();
        // the records as the firmware stores them, and a tester's reset:
        // the ECU made again from them, as at power-up
        let _ = self.ecu.persist(&mut self.storage);
        if self.ecu.take_reset_request().is_some() {
            self.ecu.restart(Ecu::from_storage(&mut self.storage, 0));
            self.resets += 1;
        }
        self.plant.receive_all(t);
        for _ in 0..(10 / self.step_ms) {
            self.t_ms += self.step_ms;
            self.plant.advance(self.t_ms).map_err(|e| SimError::Plant { t_ms: self.t_ms, source: e })?;
        }
        self.bus.swap_tap(&mut self.frames);
        Ok(&self.frames)
    }
}

/// Where a run's frames go as candump lines, and the trace's clock.
pub struct Trace<'a> {
    /// The lines.
    pub out: &'a mut dyn Write,
    /// Time of simulated 0, µs since the epoch: the k-th frame of the tick
    /// at t ms is stamped t0 + t·1000 + k µs (absolute, distinct, in send
    /// order).
    pub t0_us: u64,
    /// The channel written on each line (the interface a replay goes to).
    pub channel: &'a str,
    /// Whether the bus also carries the lockstep handshake
    /// ([`Rig::set_handshake`]): the trace is then, byte for byte, the one
    /// `hev plant --lockstep` writes against `hev ecu --lockstep` on vcan0.
    pub handshake: bool,
}

/// The wall clock now, µs since the epoch (a trace's default t0).
pub fn epoch_now_us() -> u64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_micros() as u64)
}

/// Runs a scenario; `log` receives every frame as a candump line. With
/// `realtime` each 10 ms tick starts at its absolute wall-clock deadline.
pub fn run(
    sc: &Scenario,
    params: &VehicleParams,
    log: Option<Trace<'_>>,
    realtime: bool,
) -> Result<ClosedLoop, SimError> {
    run_with(sc, params, Calibration::default(), log, realtime, None)
}

/// As [`run`], with the ECU flashed with `cal`, and the rig secured with
/// `keys` (SecOC, [`Rig::secure`]) when given.
pub fn run_with(
    sc: &Scenario,
    params: &VehicleParams,
    cal: Calibration,
    log: Option<Trace<'_>>,
    realtime: bool,
    keys: Option<&hev_protocol::secured::RigKeys>,
) -> Result<ClosedLoop, SimError> {
    let mut rig = Rig::with_calibration(params, sc.initial_soc_pct, cal, |p| p)?;
    if let Some(k) = keys {
        rig.secure(k)?;
    }
    rig.set_handshake(log.as_ref().is_some_and(|t| t.handshake));
    let total_ms = (sc.duration_s * 1000.0).round() as u64;
    let ticks = (total_ms / 10 + 1) as usize;
    let mut samples: Vec<Sample> = Vec::with_capacity(ticks);
    samples.push(rig.plant.node.plant.sample());
    let mut modes = Vec::with_capacity(ticks);
    modes.push(rig.ecu.ecu.mode());
    let mut frames = 0u64;
    let mut pacer = Pacer::new(std::time::Duration::from_millis(10));
    let mut driver = ScenarioDriver::new(sc, params);
    // the k-th frame of the tick at t ms at t0 + t·1000 + k µs
    let mut capture = log.map(|tr| (candump::Capture::new(tr.out, tr.channel), tr.t0_us));
    while rig.time_ms() < total_ms {
        let t = rig.time_ms();
        if realtime {
            pacer.wait_until(std::time::Duration::from_millis(t));
        }
        let inputs = driver.inputs(t as f64 / 1000.0, rig.plant.node.plant.vehicle_speed_mps());
        let bus = rig.tick(Some(&inputs))?;
        if let Some((c, t0_us)) = capture.as_mut() {
            for f in bus {
                c.embedded(*t0_us + t * 1000, f).map_err(SimError::Trace)?;
            }
        }
        frames += bus.len() as u64;
        samples.push(rig.plant.node.plant.sample());
        modes.push(rig.ecu.ecu.mode());
    }
    let (ecu, _, _) = rig.ecu.into_parts();
    Ok(ClosedLoop {
        result: RunResult { samples, plant: rig.plant.node.plant },
        modes,
        frames,
        ecu,
        lateness_us: pacer.lateness_us(),
    })
}
