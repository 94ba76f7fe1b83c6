//! Frames in: each input's ID, length, E2E and range check, its last good
//! values, and its supervision (timeouts, recovery after a debounce, the
//! DTCs they set and heal). Nothing that arrives is used before it passed
//! every check.
use hev_protocol::e2e::{E2eConfig, E2eReceiver};
use hev_protocol::messages::{
    DriverCommand, DriverCommandKeyOn, DriverCommandManualMgSwitch, DriverCommandModeRequest, PlantBattery,
    PlantBrakes, PlantDrive, PlantEngine, PlantMotorGenerator, PlantSync, PlantVehicle,
};
use hev_protocol::secured::Inbound;

use crate::faults::Dtc;
use crate::mg_control::MgInputs;
use crate::{Calibration, Ecu, MgSwitch};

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

pub(crate) const INPUTS: usize = 7;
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

#[derive(Clone, Copy, Debug)]
pub(crate) struct Supervisor {
    pub(crate) e2e: E2eReceiver,
    pub(crate) status: InputStatus,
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
pub(crate) struct Values {
    pub(crate) throttle_pct: f32,
    pub(crate) request: DriverCommandModeRequest,
    pub(crate) key_on: bool,
    pub(crate) manual_sun_n: f32,
    pub(crate) manual_ring_n: f32,
    pub(crate) manual_mg: MgSwitch,
    pub(crate) engine_rpm: f32,
    pub(crate) vehicle_kph: f32,
    pub(crate) soc_pct: f32,
    pub(crate) sun_applied_n: f32,
    pub(crate) ring_applied_n: f32,
    pub(crate) brake_pedal_pct: f32,
    pub(crate) mg: MgInputs,
    pub(crate) drive_limited: bool,
}

/// Everything the controller knows of its inputs: the supervisors, the
/// last good values, the counters, and the lockstep tick to answer.
pub(crate) struct Inputs {
    pub(crate) sup: [Supervisor; INPUTS],
    pub(crate) values: Values,
    pub(crate) counters: RxCounters,
    /// Received frames the CAN device reported lost.
    pub(crate) rx_overruns: u32,
    pub(crate) sync_rx: E2eReceiver,
    pub(crate) sync_tick: Option<u32>,
}

impl Inputs {
    pub(crate) fn new(cal: &Calibration) -> Self {
        Inputs {
            sup: supervisors(cal),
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
            counters: RxCounters::default(),
            rx_overruns: 0,
            sync_rx: E2eReceiver::new(14),
            sync_tick: None,
        }
    }

    pub(crate) fn status(&self, i: Input) -> InputStatus {
        self.sup.get(i as usize).map(|s| s.status).unwrap_or(InputStatus::NotYetValid)
    }

    pub(crate) fn all_valid(&self) -> bool {
        self.sup.iter().all(|s| s.status == InputStatus::Valid)
    }

    pub(crate) fn any_fault(&self) -> bool {
        self.sup.iter().any(|s| matches!(s.status, InputStatus::TimedOut | InputStatus::Failed))
    }
}

/// The input supervisors a calibration makes.
pub(crate) fn supervisors(cal: &Calibration) -> [Supervisor; INPUTS] {
    [Supervisor::new(cal.e2e_max_delta); INPUTS]
}

impl Values {
    /// Takes the values of a frame that passed every check.
    fn take(&mut self, input: Input, raw: &[u8; 8]) {
        match input {
            Input::Driver => {
                if let Ok(m) = DriverCommand::from_bytes(raw) {
                    self.throttle_pct = m.throttle_pedal_pct();
                    self.request = m.mode_request();
                    self.key_on = m.key_on() == DriverCommandKeyOn::On;
                    self.manual_sun_n = m.manual_sun_band_force_n();
                    self.manual_ring_n = m.manual_ring_band_force_n();
                    self.brake_pedal_pct = m.brake_pedal_pct();
                    self.manual_mg = match m.manual_mg_switch() {
                        DriverCommandManualMgSwitch::Forward => MgSwitch::Forward,
                        DriverCommandManualMgSwitch::Reverse => MgSwitch::Reverse,
                        _ => MgSwitch::Grounded,
                    };
                }
            }
            Input::Engine => {
                if let Ok(m) = PlantEngine::from_bytes(raw) {
                    self.engine_rpm = m.engine_speed_rpm();
                }
            }
            Input::Vehicle => {
                if let Ok(m) = PlantVehicle::from_bytes(raw) {
                    self.vehicle_kph = m.vehicle_speed_kph();
                }
            }
            Input::Battery => {
                if let Ok(m) = PlantBattery::from_bytes(raw) {
                    self.soc_pct = m.battery_soc_pct();
                    self.mg.battery_v = m.battery_voltage_v();
                    self.mg.battery_a = m.battery_current_a();
                }
            }
            Input::Brakes => {
                if let Ok(m) = PlantBrakes::from_bytes(raw) {
                    self.sun_applied_n = m.sun_band_force_n();
                    self.ring_applied_n = m.ring_band_force_n();
                }
            }
            Input::MotorGenerator => {
                if let Ok(m) = PlantMotorGenerator::from_bytes(raw) {
                    self.mg.mg_speed_rpm = m.mg_speed_rpm();
                }
            }
            Input::Drive => {
                if let Ok(m) = PlantDrive::from_bytes(raw) {
                    self.mg.discharge_limit_a = m.battery_discharge_limit_a();
                    self.mg.charge_limit_a = m.battery_charge_limit_a();
                    self.drive_limited = m.mg_drive_limited();
                }
            }
        }
    }
}

impl Ecu {
    /// Takes a frame off the bus: any ID, any length, any bytes.
    ///
    /// Out of line (as [`Ecu::step`]): the firmware's two entry points stay
    /// functions of their own under whole-program optimisation, where
    /// `ci/ecu-cost` counts their instructions.
    #[inline(never)]
    pub fn receive(&mut self, now_ms: u32, id_in: u16, extended: bool, data: &[u8]) {
        let id = id_in;
        // a diagnostic frame: to the ISO-TP connection (a driver with a
        // finer clock calls `diag_receive` itself, with microseconds)
        if !extended && (id == crate::diag::REQUEST_ID || id == crate::diag::FUNCTIONAL_ID) {
            self.diag_receive(u64::from(now_ms) * 1000, id, data);
            return;
        }
        let counters = &mut self.inputs.counters;
        // 0x28 CommunicationControl: a tester switched reception off
        if extended || !self.diag.rx_enabled() {
            counters.ignored = counters.ignored.saturating_add(1);
            return;
        }
        if id == PlantSync::ID {
            if let (Ok(m), Some(cfg)) = (PlantSync::from_bytes(data), PlantSync::SPEC.e2e)
                && self.inputs.sync_rx.check(cfg.data_id, m.as_bytes()).is_ok()
            {
                self.inputs.sync_tick = Some(m.sync_tick());
            }
            return;
        }
        // SecOC: a secured frame is held until its cryptographic PDU has
        // verified it; only an authentic one goes on
        let authentic;
        let (id, data) = if !self.secoc_provisioned() {
            (id_in, data)
        } else {
            match self.secoc_receive(now_ms, id_in, data) {
                Inbound::Plain(d) => (id_in, d),
                Inbound::Authentic(a, raw) => {
                    authentic = raw;
                    (a, &authentic[..])
                }
                Inbound::Held | Inbound::Refused(..) => return,
            }
        };
        let counters = &mut self.inputs.counters;
        let Some(input) = Input::from_id(id) else {
            counters.ignored = counters.ignored.saturating_add(1);
            return;
        };
        let Ok(raw) = <[u8; 8]>::try_from(data) else {
            counters.dlc_rejected = counters.dlc_rejected.saturating_add(1);
            self.reject(input, now_ms);
            return;
        };
        let e2e_ok = match (input.e2e(), self.inputs.sup.get_mut(input as usize)) {
            (Some(cfg), Some(s)) => s.e2e.check(cfg.data_id, &raw).is_ok(),
            _ => false,
        };
        let counters = &mut self.inputs.counters;
        if !e2e_ok {
            counters.e2e_rejected = counters.e2e_rejected.saturating_add(1);
            self.reject(input, now_ms);
            return;
        }
        if !input.in_range(&raw) {
            counters.range_rejected = counters.range_rejected.saturating_add(1);
            self.reject(input, now_ms);
            return;
        }
        counters.accepted = counters.accepted.saturating_add(1);
        self.inputs.values.take(input, &raw);
        self.accepted(input, now_ms);
    }

    /// An input's good frame: it counts as valid again once good frames
    /// have flowed for the recovery debounce.
    fn accepted(&mut self, input: Input, now_ms: u32) {
        let debounce = self.cal.recovery_debounce_ms;
        if let Some(s) = self.inputs.sup.get_mut(input as usize) {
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
        if let Some(s) = self.inputs.sup.get_mut(input as usize) {
            s.rejected = s.rejected.saturating_add(1);
            s.status = InputStatus::Failed;
            s.good_since_ms = None;
        }
        let dtc = if input.is_plant() { Dtc::PlantE2e } else { Dtc::DriverE2e };
        self.set_dtc(dtc, now_ms, input.id());
    }

    /// Times out the inputs whose last good frame is older than their
    /// timeout (DTCs set), and heals the DTCs of inputs all good again.
    pub(crate) fn supervise(&mut self, now_ms: u32) {
        let cycles = self.cal.timeout_cycles as u32;
        // the ECU's start: its first step (after a reset the clock may not
        // start at 0: a lockstep board, the in-process rig)
        let since_start = now_ms.wrapping_sub(self.schedule.first_step_ms.unwrap_or(0));
        let mut timed_out = [false; INPUTS];
        for (i, s) in self.inputs.sup.iter_mut().enumerate() {
            let cycle = INPUT_LIST.get(i).map(|x| x.cycle_time_ms() as u32).unwrap_or(10);
            let timeout = cycle * cycles;
            let stale = match s.last_ok_ms {
                Some(t) => now_ms.wrapping_sub(t) > timeout,
                // Never received: time out once the first timeout has passed since start.
                None => since_start > timeout + 1000,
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
            INPUT_LIST.into_iter().filter(|i| f(*i)).all(|i| self.inputs.status(i) == InputStatus::Valid)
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

    /// The car stands (ring band allowed).
    pub(crate) fn standstill(&self) -> bool {
        self.inputs.values.vehicle_kph.abs() < self.cal.standstill_speed_kph
    }
}
