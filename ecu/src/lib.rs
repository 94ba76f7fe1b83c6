//! HEV controller firmware: the mode logic of the paper's Table 1
//! (Charging, ICE only, Synergy), with the interlocks and input supervision
//! of a real powertrain controller.
//!
//! Sans-IO, as smoltcp: [`Ecu::receive`] takes a frame that arrived and
//! [`Ecu::step`] runs the 10 ms task at the time it is given, returning the
//! frames to send. Nothing here reads a clock or touches hardware; the
//! [`driver`] module runs the core over any `embedded_can` device, a clock
//! and a malfunction lamp pin.
//!
//! Nothing that arrives on the bus can make it panic: every frame is
//! length-, ID-, E2E- and range-checked before a value is used, and the
//! crate denies `unwrap`, `expect`, `panic!` and slice indexing.
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing, clippy::unreachable)]

pub mod calibration;
pub mod driver;
pub mod faults;
pub mod mg_control;
pub mod storage;
pub mod table1;
#[cfg(any(test, feature = "testbench"))]
pub mod testbench;

use hev_protocol::Message;
use hev_protocol::e2e::{E2eConfig, E2eReceiver, E2eSender};
use hev_protocol::messages::{
    DriverCommand, DriverCommandKeyOn, DriverCommandManualMgSwitch, DriverCommandModeRequest, EcuActuatorCommand,
    EcuActuatorCommandCmdActiveMode, EcuActuatorCommandEngineRunCmd, EcuActuatorCommandMgSwitchCmd, EcuMgCommand,
    EcuStatus, EcuStatusActiveMode, EcuSyncAck, PlantBattery, PlantBrakes, PlantDrive, PlantEngine,
    PlantMotorGenerator, PlantSync, PlantVehicle,
};
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

pub use calibration::{Calibration, Strategy};
use faults::{Dtc, FaultMemory, FreezeFrame};
use mg_control::{MgGoal, MgInputs, MgRegulator};

/// The controller's operating mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, MaxSize)]
pub enum Mode {
    /// After reset, until every supervised input is good.
    Startup,
    /// Key off: everything released.
    Standby,
    /// Table 1: sun band off, ring band on, MG generating (forward).
    Charging,
    /// Table 1: sun band on, ring band off, MG grounded.
    IceOnly,
    /// Table 1: both bands off, MG motoring (reverse).
    Synergy,
    /// The driver's sliders, through the interlocks.
    Manual,
    /// An input failed: bands released, MG grounded, throttle to idle.
    Safe,
    /// AUTO at a standstill with the brake held and charge enough: the
    /// engine is stopped (bands released, MG grounded, ignition off) until
    /// the driver lifts the brake or presses the throttle.
    EngineStop,
}

impl Mode {
    /// The DBC's name for the mode (ActiveMode's value table).
    pub fn name(self) -> &'static str {
        self.status().name().unwrap_or("?")
    }

    fn status(self) -> EcuStatusActiveMode {
        match self {
            Mode::Startup => EcuStatusActiveMode::Startup,
            Mode::Standby => EcuStatusActiveMode::Standby,
            Mode::Charging => EcuStatusActiveMode::Charging,
            Mode::IceOnly => EcuStatusActiveMode::IceOnly,
            Mode::Synergy => EcuStatusActiveMode::Synergy,
            Mode::Manual => EcuStatusActiveMode::Manual,
            Mode::Safe => EcuStatusActiveMode::Safe,
            Mode::EngineStop => EcuStatusActiveMode::EngineStop,
        }
    }

    fn command(self) -> EcuActuatorCommandCmdActiveMode {
        EcuActuatorCommandCmdActiveMode::from_raw(self.status().raw())
    }
}

/// The MG switch as the controller commands it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MgSwitch {
    /// Terminals shorted through the armature.
    Grounded,
    /// On the battery, generating above its no-load speed.
    Forward,
    /// On the battery, reversed: motoring backwards.
    Reverse,
}

impl MgSwitch {
    /// The value ECU_ActuatorCommand.MgSwitchCmd carries.
    pub fn wire(self) -> EcuActuatorCommandMgSwitchCmd {
        match self {
            MgSwitch::Grounded => EcuActuatorCommandMgSwitchCmd::Grounded,
            MgSwitch::Forward => EcuActuatorCommandMgSwitchCmd::Forward,
            MgSwitch::Reverse => EcuActuatorCommandMgSwitchCmd::Reverse,
        }
    }
}

/// What the controller commands, in physical units (before encoding).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// Sun-side band BB2.
    pub sun_band_force_n: f32,
    /// Ring-side band BB1.
    pub ring_band_force_n: f32,
    /// Converter lock-up clutch.
    pub lockup_force_n: f32,
    /// Engine throttle.
    pub throttle_pct: f32,
    /// MG switch.
    pub mg_switch: MgSwitch,
    /// Armature current the MG's drive is to follow (ECU_MgCommand).
    pub mg_current_a: f32,
    /// Ignition (ECU_ActuatorCommand.EngineRunCmd): off with the key.
    pub engine_run: bool,
}

impl Command {
    /// Bands released, MG grounded, throttle to idle (the engine keeps
    /// running).
    pub const SAFE: Command = Command {
        sun_band_force_n: 0.0,
        ring_band_force_n: 0.0,
        lockup_force_n: 0.0,
        throttle_pct: 0.0,
        mg_switch: MgSwitch::Grounded,
        mg_current_a: 0.0,
        engine_run: true,
    };
}

/// Supervised inputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Input {
    /// DRIVER_Command.
    Driver = 0,
    /// PLANT_Engine.
    Engine = 1,
    /// PLANT_Vehicle.
    Vehicle = 2,
    /// PLANT_Battery.
    Battery = 3,
    /// PLANT_Brakes.
    Brakes = 4,
    /// PLANT_MotorGenerator.
    MotorGenerator = 5,
    /// PLANT_Drive.
    Drive = 6,
}

const INPUTS: usize = 7;
const INPUT_LIST: [Input; INPUTS] =
    [Input::Driver, Input::Engine, Input::Vehicle, Input::Battery, Input::Brakes, Input::MotorGenerator, Input::Drive];

/// What the ECU needs of each input's message, as the generated constants
/// (not its `MessageSpec` table entry, whose names and signal tables an
/// image would then link: #14).
macro_rules! per_input {
    ($input:expr, $m:ident => $e:expr) => {
        match $input {
            Input::Driver => {
                type $m = DriverCommand;
                $e
            }
            Input::Engine => {
                type $m = PlantEngine;
                $e
            }
            Input::Vehicle => {
                type $m = PlantVehicle;
                $e
            }
            Input::Battery => {
                type $m = PlantBattery;
                $e
            }
            Input::Brakes => {
                type $m = PlantBrakes;
                $e
            }
            Input::MotorGenerator => {
                type $m = PlantMotorGenerator;
                $e
            }
            Input::Drive => {
                type $m = PlantDrive;
                $e
            }
        }
    };
}

impl Input {
    fn id(self) -> u16 {
        per_input!(self, M => M::ID)
    }

    fn cycle_time_ms(self) -> u16 {
        per_input!(self, M => M::CYCLE_TIME_MS)
    }

    fn e2e(self) -> Option<E2eConfig> {
        per_input!(self, M => M::E2E)
    }

    /// Every signal inside its DBC range.
    fn in_range(self, raw: &[u8; 8]) -> bool {
        per_input!(self, M => M::in_range(raw))
    }

    fn from_id(id: u16) -> Option<Input> {
        INPUT_LIST.into_iter().find(|i| i.id() == id)
    }

    fn is_plant(self) -> bool {
        !matches!(self, Input::Driver)
    }
}

/// State of one supervised input.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InputStatus {
    /// Nothing good received yet (or recovering: good frames for less than the debounce time).
    NotYetValid,
    /// Good frames within the timeout.
    Valid,
    /// No good frame within `timeout_cycles` cycles.
    TimedOut,
    /// The last frame failed its E2E or range check.
    Failed,
}

/// The input supervisors a calibration makes.
fn supervisors(cal: &Calibration) -> [Supervisor; INPUTS] {
    [Supervisor::new(cal.e2e_max_delta); INPUTS]
}

#[derive(Clone, Copy, Debug)]
struct Supervisor {
    e2e: E2eReceiver,
    status: InputStatus,
    last_ok_ms: Option<u32>,
    good_since_ms: Option<u32>,
    rejected: u32,
}

impl Supervisor {
    const fn new(max_delta: u8) -> Self {
        Supervisor {
            e2e: E2eReceiver::new(max_delta),
            status: InputStatus::NotYetValid,
            last_ok_ms: None,
            good_since_ms: None,
            rejected: 0,
        }
    }
}

/// Counters of what arrived, for diagnostics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RxCounters {
    /// Frames accepted.
    pub accepted: u32,
    /// Frames refused by E2E (CRC, counter).
    pub e2e_rejected: u32,
    /// Frames refused by a DBC range check.
    pub range_rejected: u32,
    /// Frames with a wrong DLC for their ID.
    pub dlc_rejected: u32,
    /// IDs this controller does not read.
    pub ignored: u32,
}

/// Last good values of the inputs.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Values {
    throttle_pct: f32,
    request: DriverCommandModeRequest,
    key_on: bool,
    manual_sun_n: f32,
    manual_ring_n: f32,
    manual_mg: MgSwitch,
    engine_rpm: f32,
    vehicle_kph: f32,
    soc_pct: f32,
    sun_applied_n: f32,
    ring_applied_n: f32,
    brake_pedal_pct: f32,
    mg: MgInputs,
    drive_limited: bool,
}

/// Frames one step sends.
pub type Outbox = heapless::Vec<Message, 5>;

/// The controller.
pub struct Ecu {
    cal: Calibration,
    faults: FaultMemory,
    faults_dirty: bool,
    sup: [Supervisor; INPUTS],
    values: Values,
    mode: Mode,
    mode_since_ms: u32,
    cmd: Command,
    last_step_ms: Option<u32>,
    /// Absolute schedule: first step + k × period.
    next_due_ms: Option<u32>,
    step_count: u32,
    overspeed: bool,
    request_rejected: bool,
    sync_tick: Option<u32>,
    sync_rx: E2eReceiver,
    tx_cmd: E2eSender,
    tx_status: E2eSender,
    tx_sync: E2eSender,
    deadline_misses: u32,
    rx_overruns: u32,
    counters: RxCounters,
    mg_reg: MgRegulator,
    tx_mg: E2eSender,
    drive_limited_since_ms: Option<u32>,
    mg_overspeed: bool,
    /// The brake was held since the car came to this stop (AUTO: lifting
    /// it starts the engine for the launch instead of charging on).
    braked_at_stop: bool,
    /// AUTO left Synergy because of its MG's speed (forwards: it would have
    /// charged; at the governor): not again before this time.
    synergy_retry_at_ms: Option<u32>,
}

impl Ecu {
    /// A controller with a calibration and the fault memory it found in
    /// storage.
    pub fn new(cal: Calibration, faults: FaultMemory) -> Self {
        let cal = if cal.is_plausible() { cal } else { Calibration::default() };
        let sup = supervisors(&cal);
        Ecu {
            cal,
            faults,
            faults_dirty: false,
            sup,
            values: Values {
                throttle_pct: 0.0,
                request: DriverCommandModeRequest::Auto,
                key_on: false,
                manual_sun_n: 0.0,
                manual_ring_n: 0.0,
                manual_mg: MgSwitch::Grounded,
                engine_rpm: 0.0,
                vehicle_kph: 0.0,
                soc_pct: 0.0,
                sun_applied_n: 0.0,
                ring_applied_n: 0.0,
                brake_pedal_pct: 0.0,
                mg: MgInputs::default(),
                drive_limited: false,
            },
            mode: Mode::Startup,
            mode_since_ms: 0,
            cmd: Command::SAFE,
            last_step_ms: None,
            next_due_ms: None,
            step_count: 0,
            overspeed: false,
            request_rejected: false,
            sync_tick: None,
            sync_rx: E2eReceiver::new(14),
            tx_cmd: E2eSender::new(),
            tx_status: E2eSender::new(),
            tx_sync: E2eSender::new(),
            deadline_misses: 0,
            rx_overruns: 0,
            counters: RxCounters::default(),
            mg_reg: MgRegulator::default(),
            tx_mg: E2eSender::new(),
            drive_limited_since_ms: None,
            mg_overspeed: false,
            braked_at_stop: false,
            synergy_retry_at_ms: None,
        }
    }

    /// Loads calibration and fault memory from storage: a missing, corrupt
    /// or old-version block falls back to defaults and sets a DTC.
    pub fn from_storage<S: storage::Storage>(s: &mut S, now_ms: u32) -> Self {
        let mut ecu = Ecu::new(Calibration::default(), FaultMemory::default());
        ecu.restore(s, now_ms);
        ecu
    }

    /// [`Ecu::from_storage`] in place, on an ECU just made by [`Ecu::new`]
    /// (as a driver's is at boot): its calibration (with what `new` derives
    /// from it) and its fault memory become the stored ones. A small target
    /// keeps one ECU on its stack this way, not a second one to move into
    /// its driver (#14's 4 KiB of RAM).
    pub fn restore<S: storage::Storage>(&mut self, s: &mut S, now_ms: u32) {
        let cal_ok = match storage::load::<_, Calibration>(s, storage::Block::Calibration, CALIBRATION_VERSION) {
            Ok(c) if c.is_plausible() => {
                self.cal = c;
                true
            }
            Ok(_) => false,
            Err(storage::RecordError::Storage(storage::StorageError::Empty)) => true,
            Err(_) => false,
        };
        if !cal_ok {
            self.cal = Calibration::default();
        }
        // what `new` derives from the calibration
        self.sup = supervisors(&self.cal);
        // decoded into the ECU's own fault memory, record by record: no
        // second one on the stack
        let fm = &mut self.faults;
        let read = s.read_with(storage::Block::FaultMemory, |bytes| {
            let payload = storage::record_payload(bytes, faults::FAULT_MEMORY_VERSION)?;
            fm.decode_in_place(payload).map_err(|_| storage::RecordError::Payload)
        });
        let fm_ok = match read {
            Ok(Ok(())) => true,
            Err(storage::StorageError::Empty) => {
                self.faults.clear();
                true
            }
            Ok(Err(_)) | Err(_) => {
                self.faults.clear();
                false
            }
        };
        if !cal_ok {
            self.set_dtc(Dtc::CalibrationInvalid, now_ms, 0);
        }
        if !fm_ok {
            self.set_dtc(Dtc::FaultMemoryInvalid, now_ms, 0);
        }
    }

    /// The calibration in use.
    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }

    /// The fault memory.
    pub fn faults(&self) -> &FaultMemory {
        &self.faults
    }

    /// Whether the fault memory changed since the last call (store it then).
    pub fn take_faults_dirty(&mut self) -> bool {
        core::mem::replace(&mut self.faults_dirty, false)
    }

    /// Current mode.
    pub fn mode(&self) -> Mode {
        self.mode
    }

    /// Current (ramped, interlocked) command.
    pub fn command(&self) -> &Command {
        &self.cmd
    }

    /// Status of a supervised input.
    pub fn input_status(&self, i: Input) -> InputStatus {
        self.sup.get(i as usize).map(|s| s.status).unwrap_or(InputStatus::NotYetValid)
    }

    /// The last stored E2E counter of an input (moves only on accepted frames).
    pub fn input_counter(&self, i: Input) -> Option<u8> {
        self.sup.get(i as usize).and_then(|s| s.e2e.last_counter())
    }

    /// Receive counters.
    pub fn counters(&self) -> &RxCounters {
        &self.counters
    }

    /// Whether the malfunction indicator lamp is lit.
    pub fn mil_on(&self) -> bool {
        self.faults.any_active()
    }

    /// The lockstep tick received and not yet answered (PLANT_Sync).
    pub fn sync_pending(&self) -> Option<u32> {
        self.sync_tick
    }

    /// Steps that overran their budget.
    pub fn deadline_misses(&self) -> u32 {
        self.deadline_misses
    }

    /// The driver reports that its CAN device lost `frames` received frames
    /// (a receive FIFO overrun); ECU_Status carries the count.
    pub fn report_rx_overrun(&mut self, frames: u32) {
        self.rx_overruns = self.rx_overruns.saturating_add(frames);
    }

    /// Received frames the CAN device reported lost.
    pub fn rx_overruns(&self) -> u32 {
        self.rx_overruns
    }

    /// The driver reports a step that took `elapsed_us`.
    pub fn report_step_time(&mut self, now_ms: u32, elapsed_us: u32) {
        if elapsed_us > self.cal.step_budget_us {
            self.deadline_misses = self.deadline_misses.saturating_add(1);
            self.set_dtc(Dtc::DeadlineMiss, now_ms, 0);
        }
    }

    /// When the next step is due: on an absolute schedule (the first step
    /// plus whole periods), so a late step does not shift the ones after it.
    pub fn poll_at(&self) -> u32 {
        self.next_due_ms.unwrap_or(0)
    }

    /// Takes a frame off the bus: any ID, any length, any bytes.
    ///
    /// Out of line (as [`Ecu::step`]): the firmware's two entry points stay
    /// functions of their own under whole-program optimisation, where
    /// `ci/ecu-cost` counts their instructions.
    #[inline(never)]
    pub fn receive(&mut self, now_ms: u32, id: u16, extended: bool, data: &[u8]) {
        if extended {
            self.counters.ignored = self.counters.ignored.saturating_add(1);
            return;
        }
        if id == PlantSync::ID {
            if let (Ok(m), Some(cfg)) = (PlantSync::from_bytes(data), PlantSync::SPEC.e2e)
                && self.sync_rx.check(cfg.data_id, m.as_bytes()).is_ok()
            {
                self.sync_tick = Some(m.sync_tick());
            }
            return;
        }
        let Some(input) = Input::from_id(id) else {
            self.counters.ignored = self.counters.ignored.saturating_add(1);
            return;
        };
        let Ok(raw) = <[u8; 8]>::try_from(data) else {
            self.counters.dlc_rejected = self.counters.dlc_rejected.saturating_add(1);
            self.reject(input, now_ms);
            return;
        };
        let e2e_ok = match (input.e2e(), self.sup.get_mut(input as usize)) {
            (Some(cfg), Some(s)) => s.e2e.check(cfg.data_id, &raw).is_ok(),
            _ => false,
        };
        if !e2e_ok {
            self.counters.e2e_rejected = self.counters.e2e_rejected.saturating_add(1);
            self.reject(input, now_ms);
            return;
        }
        if !input.in_range(&raw) {
            self.counters.range_rejected = self.counters.range_rejected.saturating_add(1);
            self.reject(input, now_ms);
            return;
        }
        self.counters.accepted = self.counters.accepted.saturating_add(1);
        self.take_values(input, &raw);
        let debounce = self.cal.recovery_debounce_ms;
        if let Some(s) = self.sup.get_mut(input as usize) {
            s.last_ok_ms = Some(now_ms);
            if s.status != InputStatus::Valid {
                let since = *s.good_since_ms.get_or_insert(now_ms);
                if now_ms.wrapping_sub(since) >= debounce {
                    s.status = InputStatus::Valid;
                    s.good_since_ms = None;
                }
            }
        }
    }

    fn reject(&mut self, input: Input, now_ms: u32) {
        if let Some(s) = self.sup.get_mut(input as usize) {
            s.rejected = s.rejected.saturating_add(1);
            s.status = InputStatus::Failed;
            s.good_since_ms = None;
        }
        let dtc = if input.is_plant() { Dtc::PlantE2e } else { Dtc::DriverE2e };
        self.set_dtc(dtc, now_ms, input.id());
    }

    fn take_values(&mut self, input: Input, raw: &[u8; 8]) {
        let v = &mut self.values;
        match input {
            Input::Driver => {
                if let Ok(m) = DriverCommand::from_bytes(raw) {
                    v.throttle_pct = m.throttle_pedal_pct();
                    v.request = m.mode_request();
                    v.key_on = m.key_on() == DriverCommandKeyOn::On;
                    v.manual_sun_n = m.manual_sun_band_force_n();
                    v.manual_ring_n = m.manual_ring_band_force_n();
                    v.brake_pedal_pct = m.brake_pedal_pct();
                    v.manual_mg = match m.manual_mg_switch() {
                        DriverCommandManualMgSwitch::Forward => MgSwitch::Forward,
                        DriverCommandManualMgSwitch::Reverse => MgSwitch::Reverse,
                        _ => MgSwitch::Grounded,
                    };
                }
            }
            Input::Engine => {
                if let Ok(m) = PlantEngine::from_bytes(raw) {
                    v.engine_rpm = m.engine_speed_rpm();
                }
            }
            Input::Vehicle => {
                if let Ok(m) = PlantVehicle::from_bytes(raw) {
                    v.vehicle_kph = m.vehicle_speed_kph();
                }
            }
            Input::Battery => {
                if let Ok(m) = PlantBattery::from_bytes(raw) {
                    v.soc_pct = m.battery_soc_pct();
                    v.mg.battery_v = m.battery_voltage_v();
                    v.mg.battery_a = m.battery_current_a();
                }
            }
            Input::Brakes => {
                if let Ok(m) = PlantBrakes::from_bytes(raw) {
                    v.sun_applied_n = m.sun_band_force_n();
                    v.ring_applied_n = m.ring_band_force_n();
                }
            }
            Input::MotorGenerator => {
                if let Ok(m) = PlantMotorGenerator::from_bytes(raw) {
                    v.mg.mg_speed_rpm = m.mg_speed_rpm();
                }
            }
            Input::Drive => {
                if let Ok(m) = PlantDrive::from_bytes(raw) {
                    v.mg.discharge_limit_a = m.battery_discharge_limit_a();
                    v.mg.charge_limit_a = m.battery_charge_limit_a();
                    v.drive_limited = m.mg_drive_limited();
                }
            }
        }
    }

    fn freeze(&self, now_ms: u32, can_id: u16) -> FreezeFrame {
        FreezeFrame {
            time_ms: now_ms,
            mode: self.mode,
            engine_speed_rpm: self.values.engine_rpm,
            vehicle_speed_kph: self.values.vehicle_kph,
            soc_pct: self.values.soc_pct,
            throttle_pct: self.values.throttle_pct,
            can_id,
        }
    }

    fn set_dtc(&mut self, dtc: Dtc, now_ms: u32, can_id: u16) {
        let ff = self.freeze(now_ms, can_id);
        if self.faults.set(dtc, ff) {
            self.faults_dirty = true;
        }
    }

    fn heal_dtc(&mut self, dtc: Dtc) {
        if self.faults.heal(dtc) {
            self.faults_dirty = true;
        }
    }

    /// Runs the control task at `now_ms`; returns the frames to send.
    #[inline(never)]
    pub fn step(&mut self, now_ms: u32) -> Outbox {
        let dt_ms = match self.last_step_ms {
            Some(t) => now_ms.wrapping_sub(t).min(100),
            None => self.cal.task_period_ms as u32,
        };
        self.last_step_ms = Some(now_ms);
        let period = self.cal.task_period_ms as u32;
        let mut next = self.next_due_ms.map_or(now_ms, |d| d).wrapping_add(period);
        if now_ms.wrapping_sub(next) as i32 >= 0 {
            // more than a period behind: resume from now instead of bursting
            next = now_ms.wrapping_add(period);
        }
        self.next_due_ms = Some(next);
        self.step_count = self.step_count.wrapping_add(1);
        self.supervise(now_ms);
        let mode = self.decide_mode(now_ms);
        if mode != self.mode {
            self.mode = mode;
            self.mode_since_ms = now_ms;
        }
        let target = self.target(mode);
        self.apply(target, dt_ms as f32 / 1000.0, now_ms);
        self.outbox()
    }

    fn supervise(&mut self, now_ms: u32) {
        let cycles = self.cal.timeout_cycles as u32;
        let mut timed_out = [false; INPUTS];
        for (i, s) in self.sup.iter_mut().enumerate() {
            let cycle = INPUT_LIST.get(i).map(|x| x.cycle_time_ms() as u32).unwrap_or(10);
            let timeout = cycle * cycles;
            let stale = match s.last_ok_ms {
                Some(t) => now_ms.wrapping_sub(t) > timeout,
                // Never received: time out once the first timeout has passed since start.
                None => now_ms > timeout + 1000,
            };
            if stale && s.status != InputStatus::TimedOut {
                s.status = InputStatus::TimedOut;
                s.good_since_ms = None;
                s.e2e.reset();
                if let Some(t) = timed_out.get_mut(i) {
                    *t = true;
                }
            }
        }
        for (i, t) in timed_out.iter().enumerate() {
            if *t {
                let input = INPUT_LIST.get(i).copied().unwrap_or(Input::Driver);
                let dtc = if input.is_plant() { Dtc::PlantTimeout } else { Dtc::DriverTimeout };
                self.set_dtc(dtc, now_ms, input.id());
            }
        }
        // Heal DTCs whose inputs are all good again.
        let all = |f: &dyn Fn(Input) -> bool| {
            INPUT_LIST.into_iter().filter(|i| f(*i)).all(|i| self.input_status(i) == InputStatus::Valid)
        };
        let driver_ok = all(&|i| !i.is_plant());
        let plant_ok = all(&|i| i.is_plant());
        if driver_ok {
            self.heal_dtc(Dtc::DriverTimeout);
            self.heal_dtc(Dtc::DriverE2e);
        }
        if plant_ok {
            self.heal_dtc(Dtc::PlantTimeout);
            self.heal_dtc(Dtc::PlantE2e);
        }
    }

    fn all_inputs_valid(&self) -> bool {
        self.sup.iter().all(|s| s.status == InputStatus::Valid)
    }

    fn standstill(&self) -> bool {
        self.values.vehicle_kph.abs() < self.cal.standstill_speed_kph
    }

    fn mode_allowed(&self, m: Mode) -> bool {
        let v = &self.values;
        match m {
            Mode::Charging => self.standstill() && v.soc_pct < self.cal.soc_ceiling_pct,
            Mode::Synergy => v.soc_pct > self.cal.soc_floor_pct && !self.mg_overspeed,
            _ => true,
        }
    }

    /// AUTO: Table 1's modes chosen to sustain the charge (`soc_target_pct`).
    /// - At a standstill, the throttle in the charging range: with the
    ///   brake held and charge enough, the engine stops; otherwise Charging
    ///   (below the target with the brake held; always without it, as in
    ///   the paper's recharge run), unless the battery is full. Lifting the
    ///   brake held at this stop is a launch: ICE only, the engine started.
    /// - Moving, ICE only; Synergy only to spend a surplus (SOC above the
    ///   target plus its hysteresis) when the driver asks for power (the
    ///   paper's throttle threshold) from `synergy_assist_min_speed_kph`,
    ///   where its MG motors. Below that speed Synergy's sun turns forwards
    ///   up to the governor, which takes the throttle back: the launches
    ///   and the city go through the converter. (Measured on the cycles:
    ///   README, "Drive cycles".)
    ///
    /// Every threshold has a hysteresis that favours the present mode.
    fn auto_choice(&self, now_ms: u32) -> Mode {
        let c = &self.cal;
        let v = &self.values;
        let cur = self.mode;
        let stay = |m: Mode, band: f32| if cur == m { band } else { 0.0 };
        let (h, hs) = (c.throttle_hysteresis_pct, c.soc_hysteresis_pct);
        let idle_range =
            v.throttle_pct <= c.charge_throttle_max_pct + stay(Mode::Charging, h).max(stay(Mode::EngineStop, h));
        if self.standstill() && idle_range {
            let braked = v.brake_pedal_pct >= c.engine_stop_brake_pct;
            if self.braked_at_stop && !braked {
                return Mode::IceOnly; // the driver lifted the brake: the launch
            }
            let not_full = v.soc_pct < c.soc_ceiling_pct - hs + stay(Mode::Charging, hs);
            let low = match c.strategy {
                Strategy::ChargeSustaining => v.soc_pct < c.soc_target_pct - hs + stay(Mode::Charging, hs),
                // ECMS: Charging costs its fuel power less s times the power
                // it puts in the battery; the engine stopped costs nothing.
                Strategy::Ecms => {
                    let p_batt_kw = v.mg.battery_v * c.charge_current_a / 1000.0;
                    let margin = 0.05 * c.ecms_charge_fuel_kw * (1.0 - 2.0 * stay(Mode::Charging, 1.0));
                    self.ecms_factor() * p_batt_kw > c.ecms_charge_fuel_kw + margin
                }
            };
            if braked && !low {
                return Mode::EngineStop;
            }
            if not_full {
                return Mode::Charging;
            }
        }
        // Moving: ICE only, unless the charge is above the target and the
        // driver asks for power at speed, where Synergy's MG motors (it
        // spends the surplus; kept while the MG does not turn forwards,
        // within the governor's speed and above the floor).
        let s = stay(Mode::Synergy, 1.0);
        let mg_rpm = v.mg.mg_speed_rpm;
        let retry_due = self.synergy_retry_at_ms.is_none_or(|t| now_ms.wrapping_sub(t) < u32::MAX / 2);
        let admissible = !self.mg_overspeed
            && v.soc_pct > c.soc_floor_pct + hs * (1.0 - s)
            && (s == 1.0 || retry_due)
            && (s == 0.0 || (mg_rpm < c.synergy_sun_margin_rpm && mg_rpm.abs() < c.mg_governor_rpm));
        let surplus = match c.strategy {
            Strategy::ChargeSustaining => v.soc_pct > c.soc_target_pct + hs - 2.0 * hs * s,
            // ECMS: a battery J spent in Synergy saves that much fuel: worth
            // it while s prices it lower (5 % hysteresis)
            Strategy::Ecms => self.ecms_factor() < c.ecms_assist_fuel_per_battery_j * (0.95 + 0.1 * s),
        };
        let at_speed = v.vehicle_kph >= c.synergy_assist_min_speed_kph * (1.0 - 0.1 * s); // kept down to 90 %
        let wants_power = v.throttle_pct >= c.synergy_throttle_min_pct - h * s;
        if admissible && surplus && at_speed && wants_power { Mode::Synergy } else { Mode::IceOnly }
    }

    /// ECMS: the price of a battery J in fuel J at this SOC (never negative).
    fn ecms_factor(&self) -> f32 {
        let c = &self.cal;
        (c.ecms_equivalence_factor + c.ecms_soc_gain_per_pct * (c.soc_target_pct - self.values.soc_pct)).max(0.0)
    }

    fn decide_mode(&mut self, now_ms: u32) -> Mode {
        self.request_rejected = false;
        let braked = self.values.brake_pedal_pct >= self.cal.engine_stop_brake_pct;
        self.braked_at_stop = self.standstill() && (braked || self.braked_at_stop);
        if !self.all_inputs_valid() {
            let any_fault = self.sup.iter().any(|s| matches!(s.status, InputStatus::TimedOut | InputStatus::Failed));
            return if self.mode == Mode::Startup && !any_fault { Mode::Startup } else { Mode::Safe };
        }
        if !self.values.key_on {
            return Mode::Standby;
        }
        let wanted = match self.values.request {
            DriverCommandModeRequest::Manual => return Mode::Manual,
            DriverCommandModeRequest::Charging => Some(Mode::Charging),
            DriverCommandModeRequest::IceOnly => Some(Mode::IceOnly),
            DriverCommandModeRequest::Synergy => Some(Mode::Synergy),
            DriverCommandModeRequest::Auto | DriverCommandModeRequest::Unknown(_) => None,
        };
        let candidate = match wanted {
            Some(m) if self.mode_allowed(m) => m,
            Some(_) => {
                self.request_rejected = true;
                self.auto_choice(now_ms)
            }
            None => self.auto_choice(now_ms),
        };
        let in_table1 = matches!(self.mode, Mode::Charging | Mode::IceOnly | Mode::Synergy);
        let dwell_over = now_ms.wrapping_sub(self.mode_since_ms) >= self.cal.min_dwell_ms;
        let next =
            if in_table1 && candidate != self.mode && !dwell_over && self.mode_allowed(self.mode) && wanted.is_none() {
                self.mode
            } else {
                candidate
            };
        let mg_rpm = self.values.mg.mg_speed_rpm;
        if self.mode == Mode::Synergy
            && next != Mode::Synergy
            && (mg_rpm >= self.cal.synergy_sun_margin_rpm || mg_rpm.abs() >= self.cal.mg_governor_rpm)
        {
            self.synergy_retry_at_ms = Some(now_ms.wrapping_add(self.cal.synergy_retry_ms));
        }
        next
    }

    fn target(&self, mode: Mode) -> Command {
        let v = &self.values;
        let manual = table1::ManualSliders {
            sun_band_force_n: v.manual_sun_n,
            ring_band_force_n: v.manual_ring_n,
            mg_switch: v.manual_mg,
        };
        table1::command(mode, &self.cal, v.throttle_pct, &manual)
    }

    /// The interlocks, then the ramps: what is actually commanded.
    fn apply(&mut self, mut t: Command, dt_s: f32, now_ms: u32) {
        self.soc_and_standstill_interlocks(&mut t);
        self.band_interlock(&mut t);
        self.overspeed_cut(&mut t, now_ms);
        self.mg_supervision(&mut t, now_ms);
        t.mg_current_a = self.mg_current(&t, dt_s);
        self.cmd = self.ramped(&t, dt_s);
    }

    /// The current the drive is to follow: Charging regulates the battery
    /// current, Synergy reacts the carrier, both within the BMS's limits
    /// (`mg_control`). Grounded: none.
    fn mg_current(&mut self, t: &Command, dt_s: f32) -> f32 {
        let goal = match t.mg_switch {
            MgSwitch::Grounded => MgGoal::Off,
            MgSwitch::Forward => MgGoal::Charge,
            MgSwitch::Reverse => MgGoal::React,
        };
        self.mg_reg.step(goal, &self.cal, &self.values.mg, dt_s)
    }

    /// MG over-speed (throttle cut, Synergy refused, DTC) and the drive's
    /// limiter acting on the ECU's command for longer than the debounce
    /// (DTC: the ECU asked for more than the hardware gives).
    fn mg_supervision(&mut self, t: &mut Command, now_ms: u32) {
        let c = self.cal;
        let rpm = self.values.mg.mg_speed_rpm.abs();
        self.mg_overspeed = self.overspeed_latch(
            self.mg_overspeed,
            rpm,
            c.mg_overspeed_rpm,
            (Dtc::MgOverspeed, PlantMotorGenerator::ID),
            now_ms,
        );
        if t.mg_switch == MgSwitch::Reverse {
            t.throttle_pct *= mg_control::synergy_throttle_share(&c, rpm);
        }
        if self.mg_overspeed {
            t.throttle_pct = 0.0;
        }
        if self.values.drive_limited && self.cmd.mg_switch != MgSwitch::Grounded {
            let since = *self.drive_limited_since_ms.get_or_insert(now_ms);
            if now_ms.wrapping_sub(since) >= c.drive_limit_debounce_ms {
                self.set_dtc(Dtc::MgDriveLimit, now_ms, PlantDrive::ID);
            }
        } else {
            self.drive_limited_since_ms = None;
            self.heal_dtc(Dtc::MgDriveLimit);
        }
    }

    /// No charging above the SOC ceiling, no motoring below the floor; the
    /// ring band only at standstill.
    fn soc_and_standstill_interlocks(&self, t: &mut Command) {
        let c = &self.cal;
        let soc = self.values.soc_pct;
        if (t.mg_switch == MgSwitch::Forward && soc >= c.soc_ceiling_pct)
            || (t.mg_switch == MgSwitch::Reverse && soc <= c.soc_floor_pct)
        {
            t.mg_switch = MgSwitch::Grounded;
        }
        if !self.standstill() {
            t.ring_band_force_n = 0.0;
        }
    }

    /// Never both bands: one is applied only once the other is released
    /// (commanded and as the plant reports it).
    fn band_interlock(&mut self, t: &mut Command) {
        let v = &self.values;
        let released = self.cal.band_released_n;
        let sun_held = self.cmd.sun_band_force_n > released || v.sun_applied_n > released;
        let ring_held = self.cmd.ring_band_force_n > released || v.ring_applied_n > released;
        let want_sun = t.sun_band_force_n > released;
        let want_ring = t.ring_band_force_n > released;
        if want_sun && want_ring {
            // Only MANUAL can ask for both: keep the one already applied.
            self.request_rejected = true;
            if sun_held {
                t.ring_band_force_n = 0.0;
            } else if ring_held {
                t.sun_band_force_n = 0.0;
            } else {
                t.sun_band_force_n = 0.0;
                t.ring_band_force_n = 0.0;
            }
        }
        if t.sun_band_force_n > released && ring_held {
            t.sun_band_force_n = 0.0;
        }
        if t.ring_band_force_n > released && sun_held {
            t.ring_band_force_n = 0.0;
        }
    }

    /// Engine over-speed: throttle cut (with a DTC), restored below the hysteresis.
    fn overspeed_cut(&mut self, t: &mut Command, now_ms: u32) {
        let rpm = self.values.engine_rpm;
        self.overspeed = self.overspeed_latch(
            self.overspeed,
            rpm,
            self.cal.overspeed_rpm,
            (Dtc::EngineOverspeed, PlantEngine::ID),
            now_ms,
        );
        if self.overspeed {
            t.throttle_pct = 0.0;
        }
    }

    /// An over-speed latch, engine's or MG's: set (with its DTC, naming the
    /// frame) above `limit`, healed once below `limit` less the calibration's
    /// over-speed hysteresis; returns the new state.
    fn overspeed_latch(&mut self, latched: bool, rpm: f32, limit: f32, (dtc, can_id): (Dtc, u16), now_ms: u32) -> bool {
        if rpm > limit {
            if !latched {
                self.set_dtc(dtc, now_ms, can_id);
            }
            true
        } else if rpm < limit - self.cal.overspeed_hysteresis_rpm && latched {
            self.heal_dtc(dtc);
            false
        } else {
            latched
        }
    }

    /// The command after the ramps, within the DBC ranges of the command signals.
    fn ramped(&self, t: &Command, dt_s: f32) -> Command {
        type A = EcuActuatorCommand;
        let released = self.cal.band_released_n;
        let step = self.cal.band_ramp_n_per_s * dt_s;
        let ramp = |from: f32, to: f32, (lo, hi): (f32, f32)| {
            let to = clamp(to, lo, hi);
            if to > from { (from + step).min(to) } else { (from - step).max(to) }
        };
        let mut next = Command {
            sun_band_force_n: ramp(
                self.cmd.sun_band_force_n,
                t.sun_band_force_n,
                (A::SUN_BAND_FORCE_CMD_N_MIN, A::SUN_BAND_FORCE_CMD_N_MAX),
            ),
            ring_band_force_n: ramp(
                self.cmd.ring_band_force_n,
                t.ring_band_force_n,
                (A::RING_BAND_FORCE_CMD_N_MIN, A::RING_BAND_FORCE_CMD_N_MAX),
            ),
            lockup_force_n: ramp(
                self.cmd.lockup_force_n,
                t.lockup_force_n,
                (A::LOCKUP_CLUTCH_FORCE_CMD_N_MIN, A::LOCKUP_CLUTCH_FORCE_CMD_N_MAX),
            ),
            throttle_pct: clamp(t.throttle_pct, A::ENGINE_THROTTLE_CMD_PCT_MIN, A::ENGINE_THROTTLE_CMD_PCT_MAX),
            mg_switch: t.mg_switch,
            mg_current_a: clamp(t.mg_current_a, EcuMgCommand::MG_CURRENT_CMD_A_MIN, EcuMgCommand::MG_CURRENT_CMD_A_MAX),
            engine_run: t.engine_run,
        };
        // The ramp can never produce both: a band still above `released` on
        // its way down keeps the other at zero (checked above), and this
        // holds the invariant against any calibration.
        if next.sun_band_force_n > released && next.ring_band_force_n > released {
            next.ring_band_force_n = 0.0;
        }
        next
    }

    fn outbox(&mut self) -> Outbox {
        let mut out = Outbox::new();
        let c = self.cmd;
        let mut m = EcuActuatorCommand::new();
        m.set_sun_band_force_cmd_n_saturating(c.sun_band_force_n);
        m.set_ring_band_force_cmd_n_saturating(c.ring_band_force_n);
        m.set_lockup_clutch_force_cmd_n_saturating(c.lockup_force_n);
        m.set_engine_throttle_cmd_pct_saturating(c.throttle_pct);
        m.set_mg_switch_cmd(c.mg_switch.wire());
        m.set_engine_run_cmd(if c.engine_run {
            EcuActuatorCommandEngineRunCmd::Run
        } else {
            EcuActuatorCommandEngineRunCmd::Off
        });
        m.set_cmd_active_mode(self.mode.command());
        let mut msg = Message::from(m);
        msg.protect(&mut self.tx_cmd);
        let _ = out.push(msg);
        let mut g = EcuMgCommand::new();
        g.set_mg_current_cmd_a_saturating(if c.mg_switch == MgSwitch::Grounded { 0.0 } else { c.mg_current_a });
        g.set_regen_brake_torque_nm_saturating(0);
        let mut msg = Message::from(g);
        msg.protect(&mut self.tx_mg);
        let _ = out.push(msg);
        let status_every = (EcuStatus::SPEC.cycle_time_ms as u32 / self.cal.task_period_ms.max(1) as u32).max(1);
        if self.step_count % status_every == 1 || status_every == 1 {
            let _ = out.push(self.status_message());
        }
        // The lockstep answer goes last: the plant integrates once it has
        // it, so every frame of this step must be on the bus before it.
        if let Some(tick) = self.sync_tick.take() {
            let mut a = EcuSyncAck::new();
            a.set_sync_tick_echo_saturating(tick);
            let mut msg = Message::from(a);
            msg.protect(&mut self.tx_sync);
            let _ = out.push(msg);
        }
        out
    }

    fn status_message(&mut self) -> Message {
        let f = &self.faults;
        let mut s = EcuStatus::new();
        s.set_active_mode(self.mode.status());
        s.set_mil_on(f.any_active());
        s.set_fault_driver_timeout(f.is_active(Dtc::DriverTimeout));
        s.set_fault_driver_e2e(f.is_active(Dtc::DriverE2e));
        s.set_fault_plant_timeout(f.is_active(Dtc::PlantTimeout));
        s.set_fault_plant_e2e(f.is_active(Dtc::PlantE2e));
        s.set_fault_engine_overspeed(f.is_active(Dtc::EngineOverspeed));
        s.set_fault_calibration(f.is_active(Dtc::CalibrationInvalid));
        s.set_fault_request_rejected(self.request_rejected);
        s.set_fault_deadline_miss(f.is_active(Dtc::DeadlineMiss));
        s.set_fault_mg_drive_limit(f.is_active(Dtc::MgDriveLimit));
        s.set_fault_mg_overspeed(f.is_active(Dtc::MgOverspeed));
        s.set_dtc_count_saturating(f.records.len().min(255) as u8);
        s.set_deadline_miss_count_saturating(self.deadline_misses.min(255) as u8);
        s.set_soc_target_pct_saturating(self.cal.soc_target_pct);
        s.set_rx_overrun_count_saturating(self.rx_overruns.min(255) as u8);
        let mut msg = Message::from(s);
        msg.protect(&mut self.tx_status);
        msg
    }
}

fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    if x.is_nan() { lo } else { clamp_f32(x, lo, hi) }
}

/// `x` held to `lo..=hi` by `f32::clamp`'s two comparisons, without its
/// panic when `lo > hi` (a calibration can be made so): that panic formats
/// floats, which would link core's float formatting into the image (#14).
pub(crate) fn clamp_f32(x: f32, lo: f32, hi: f32) -> f32 {
    let mut x = x;
    if x < lo {
        x = lo;
    }
    if x > hi {
        x = hi;
    }
    x
}

/// Layout version of the calibration record.
pub const CALIBRATION_VERSION: u16 = 4;
