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
//!
//! One type, [`Ecu`], its `impl` split by concern as smoltcp splits its
//! interface's: [`inputs`] (frames in, supervision), `decision` (the mode,
//! AUTO's strategies), `actuation` (Table 1's target, interlocks, ramps,
//! the MG's current), `outbox` (frames out), `records` (restore, DTCs);
//! this file the type, its schedule and its accessors.
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]
#![deny(clippy::unwrap_used, clippy::expect_used, clippy::panic, clippy::indexing_slicing, clippy::unreachable)]

mod actuation;
pub mod bus_state;
pub mod calibration;
pub mod calmeas;
mod decision;
pub mod diag;
pub mod driver;
pub mod faults;
pub mod fee;
pub mod inputs;
pub mod isotp;
pub mod mg_control;
mod outbox;
mod records;
mod schedule;
pub mod secure;
pub mod storage;
pub mod table1;
#[cfg(any(test, feature = "testbench"))]
pub mod testbench;
pub mod uds;
pub mod xcp;

use hev_protocol::messages::{EcuActuatorCommandCmdActiveMode, EcuActuatorCommandMgSwitchCmd, EcuStatusActiveMode};
use postcard::experimental::max_size::MaxSize;
use serde::{Deserialize, Serialize};

use actuation::Latches;
pub(crate) use actuation::clamp_f32;
pub use bus_state::ControllerState;
pub use calibration::{Calibration, EcmsParams, Strategy};
use decision::Decision;
use faults::FaultMemory;
use inputs::Inputs;
pub use inputs::{Input, InputStatus, RxCounters};
use mg_control::MgRegulator;
pub use outbox::Outbox;
use outbox::Senders;
use schedule::Schedule;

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
    /// Every mode.
    pub const ALL: [Mode; 8] = [
        Mode::Startup,
        Mode::Standby,
        Mode::Charging,
        Mode::IceOnly,
        Mode::Synergy,
        Mode::Manual,
        Mode::Safe,
        Mode::EngineStop,
    ];

    /// The DBC's name for the mode (ActiveMode's value table).
    pub fn name(self) -> &'static str {
        self.status().name().unwrap_or("?")
    }

    /// The mode of a DBC name ([`Mode::name`]'s inverse).
    pub fn from_name(name: &str) -> Option<Mode> {
        Mode::ALL.into_iter().find(|m| m.name() == name)
    }

    /// The mode's number on the wire (ActiveMode's value table; DID 0x0100).
    pub fn code(self) -> u8 {
        self.status().raw() as u8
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

/// The controller.
pub struct Ecu {
    cal: Calibration,
    /// The calibration changed (0x2E): to be stored.
    cal_dirty: bool,
    faults: FaultMemory,
    faults_dirty: bool,
    /// The key as the last step saw it, and whether the operation cycle it
    /// began has had its first step (the monitors run): ISO 14229-1's
    /// operation cycle for the DTC status bits.
    key_was_on: bool,
    cycle_monitors_pending: bool,
    inputs: Inputs,
    decision: Decision,
    latches: Latches,
    /// The command in force (ramped, interlocked).
    cmd: Command,
    mg_reg: MgRegulator,
    schedule: Schedule,
    tx: Senders,
    diag: diag::Diag,
    /// The CAN controller's state, as the board last reported it.
    controller: bus_state::ControllerState,
    /// Times it went bus-off.
    bus_off_count: u32,
    /// The calibration as last stored (XCP's reference page).
    cal_reference: Calibration,
    /// XCP: the slave and its packets to send.
    xcp: calmeas::XcpLink,
    /// SecOC: the keys, the freshness master, the secured frames' senders
    /// and receivers.
    security: secure::Security,
}

impl Ecu {
    /// A controller with a calibration and the fault memory it found in
    /// storage.
    pub fn new(cal: Calibration, faults: FaultMemory) -> Self {
        let cal = if cal.is_plausible() { cal } else { Calibration::default() };
        Ecu {
            inputs: Inputs::new(&cal),
            cal,
            cal_dirty: false,
            faults,
            faults_dirty: false,
            key_was_on: false,
            cycle_monitors_pending: false,
            decision: Decision::new(),
            latches: Latches::default(),
            cmd: Command::SAFE,
            mg_reg: MgRegulator::default(),
            schedule: Schedule::new(),
            tx: Senders::new(),
            diag: diag::Diag::new(),
            controller: bus_state::ControllerState::ErrorActive,
            bus_off_count: 0,
            cal_reference: cal,
            xcp: calmeas::XcpLink::default(),
            security: secure::Security::new(),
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

    /// Current mode.
    pub fn mode(&self) -> Mode {
        self.decision.mode
    }

    /// Current (ramped, interlocked) command.
    pub fn command(&self) -> &Command {
        &self.cmd
    }

    /// Status of a supervised input.
    pub fn input_status(&self, i: Input) -> InputStatus {
        self.inputs.status(i)
    }

    /// The last stored E2E counter of an input (moves only on accepted frames).
    pub fn input_counter(&self, i: Input) -> Option<u8> {
        self.inputs.sup.get(i as usize).and_then(|s| s.e2e.last_counter())
    }

    /// Receive counters.
    pub fn counters(&self) -> &RxCounters {
        &self.inputs.counters
    }

    /// Whether the malfunction indicator lamp is lit.
    pub fn mil_on(&self) -> bool {
        self.faults.any_active()
    }

    /// The lockstep tick received and not yet answered (PLANT_Sync).
    pub fn sync_pending(&self) -> Option<u32> {
        self.inputs.sync_tick
    }

    /// The driver reports that its CAN device lost `frames` received frames
    /// (a receive FIFO overrun); ECU_Status carries the count.
    pub fn report_rx_overrun(&mut self, frames: u32) {
        self.inputs.rx_overruns = self.inputs.rx_overruns.saturating_add(frames);
    }

    /// Received frames the CAN device reported lost.
    pub fn rx_overruns(&self) -> u32 {
        self.inputs.rx_overruns
    }
}

/// Layout version of the calibration record.
pub const CALIBRATION_VERSION: u16 = 5;
