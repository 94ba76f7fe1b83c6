//! The plant as a node on the bus: takes ECU_ActuatorCommand, ECU_MgCommand,
//! DRIVER_Environment and the brake pedal of DRIVER_Command (E2E-checked),
//! sends its frames at their DBC cycle times, and applies safe actuator
//! defaults when the ECU goes quiet. The brake pedal works the friction
//! brakes through the hydraulics whatever the ECU does.
//!
//! Secured ([`PlantNode::secure`], #31): it takes the ECU's commands and the
//! driver's brake pedal only once their SecOC PDUs verified them, follows
//! the ECU's freshness sync, and sends PLANT_Battery's PDU.
use embedded_can::{Frame, nb::Can};
use hev_plant::{Actuators, Environment, MgSwitch, Plant, VehicleParams};
use hev_protocol::Message;
use hev_protocol::e2e::{E2eReceiver, E2eSender};
use hev_protocol::messages::*;
use hev_protocol::secoc::{FreshnessSlave, MacKey};
use hev_protocol::secured::{self, Inbound, RigKeys, SecuredReceiver, SecuredSender, SecuredStats};

/// No ECU command for this long: safe defaults.
pub const COMMAND_TIMEOUT_MS: u64 = 100;

/// The plant node.
pub struct PlantNode {
    /// The physics.
    pub plant: Plant,
    act: Actuators,
    env: Environment,
    last_cmd_ms: Option<u64>,
    /// The mode the last command it applied carried (None: none yet).
    applied_mode: Option<EcuActuatorCommandCmdActiveMode>,
    last_mg_ms: Option<u64>,
    /// ECU_MgCommand's values: armature current, regenerative wheel torque.
    mg_cmd: (f64, f64),
    brake_pedal_pct: f64,
    rx_cmd: E2eReceiver,
    rx_mg: E2eReceiver,
    rx_env: E2eReceiver,
    rx_drv: E2eReceiver,
    tx: [E2eSender; 10],
    sync_tx: E2eSender,
    /// Frames refused (E2E, DLC, range).
    pub rejected: u64,
    /// Whether the safe defaults are in force.
    pub safe_defaults: bool,
    security: Option<Box<PlantSecurity>>,
}

/// The plant's SecOC: the keys it needs, its view of the ECU's freshness
/// master, a receiver per secured frame it reads, PLANT_Battery's sender.
struct PlantSecurity {
    driver: MacKey,
    ecu: MacKey,
    plant: MacKey,
    slave: FreshnessSlave,
    rx_cmd: SecuredReceiver,
    rx_mg: SecuredReceiver,
    rx_drv: SecuredReceiver,
    tx_battery: SecuredSender,
    /// The node's own counts (syncs, frames sent unsecured); the
    /// receivers keep theirs.
    stats: PlantSecOcStats,
}

/// What the plant's SecOC has seen.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlantSecOcStats {
    /// Sync frames taken.
    pub syncs: u32,
    /// Sync frames refused (a MAC, a replay, a trip below the last).
    pub syncs_refused: u32,
    /// ECU_ActuatorCommand's receiver.
    pub actuator_command: SecuredStats,
    /// ECU_MgCommand's.
    pub mg_command: SecuredStats,
    /// DRIVER_Command's (the brake pedal).
    pub driver_command: SecuredStats,
    /// PLANT_Battery frames sent without a PDU (no sync taken yet).
    pub unsecured_sent: u32,
}

impl PlantSecurity {
    /// A frame through the receivers (the sync taken here).
    fn receive<'a>(&mut self, id: u16, data: &'a [u8]) -> Inbound<'a> {
        if id == secured::SYNC_ID {
            match self.slave.take_sync(&self.ecu, data) {
                Ok(_) => self.stats.syncs += 1,
                Err(_) => self.stats.syncs_refused += 1,
            }
            return Inbound::Held;
        }
        let sync = self.slave.latest();
        self.rx_cmd
            .take(&self.ecu, sync, id, data)
            .or_else(|| self.rx_mg.take(&self.ecu, sync, id, data))
            .or_else(|| self.rx_drv.take(&self.driver, sync, id, data))
            .unwrap_or(Inbound::Plain(data))
    }

    /// What it has seen: the receivers' own counts with the node's.
    fn stats(&self) -> PlantSecOcStats {
        PlantSecOcStats {
            actuator_command: self.rx_cmd.stats,
            mg_command: self.rx_mg.stats,
            driver_command: self.rx_drv.stats,
            ..self.stats
        }
    }
}

/// The plant's actuators for a controller command (the open-loop runs
/// apply Table 1 through this).
pub fn actuators_from(c: &hev_ecu::Command) -> Actuators {
    Actuators {
        sun_band_force_n: c.sun_band_force_n as f64,
        ring_band_force_n: c.ring_band_force_n as f64,
        throttle_pct: c.throttle_pct as f64,
        mg_switch: mg_switch_from(c.mg_switch.wire()),
        lockup_force_n: c.lockup_force_n as f64,
        mg_current_cmd_a: c.mg_current_a as f64,
        ignition_on: c.engine_run,
        ..Actuators::SAFE
    }
}

/// The switch position a command on the wire selects (an unknown value:
/// grounded, the safe position).
pub fn mg_switch_from(w: EcuActuatorCommandMgSwitchCmd) -> MgSwitch {
    match w {
        EcuActuatorCommandMgSwitchCmd::Forward => MgSwitch::Forward,
        EcuActuatorCommandMgSwitchCmd::Reverse => MgSwitch::Reverse,
        EcuActuatorCommandMgSwitchCmd::Grounded | EcuActuatorCommandMgSwitchCmd::Unknown(_) => MgSwitch::Grounded,
    }
}

impl PlantNode {
    /// A plant node for a vehicle.
    pub fn new(params: VehicleParams, initial_soc_pct: f64) -> Self {
        let mut plant = Plant::new(params);
        plant.set_soc(initial_soc_pct / 100.0);
        PlantNode {
            plant,
            act: Actuators::SAFE,
            env: Environment::default(),
            last_cmd_ms: None,
            applied_mode: None,
            last_mg_ms: None,
            mg_cmd: (0.0, 0.0),
            brake_pedal_pct: 0.0,
            rx_cmd: E2eReceiver::new(3),
            rx_mg: E2eReceiver::new(3),
            rx_env: E2eReceiver::new(3),
            rx_drv: E2eReceiver::new(3),
            tx: [E2eSender::new(); 10],
            sync_tx: E2eSender::new(),
            rejected: 0,
            safe_defaults: true,
            security: None,
        }
    }

    /// Secures the node with a rig's keys (#31): from now on it acts on a
    /// command or a brake pedal only once its SecOC PDU verified it, and
    /// sends PLANT_Battery's PDU once it has taken the ECU's sync. `resume`:
    /// the cycle it last took, as its records would keep it across its own
    /// reset (it then takes only newer syncs); None: a new node.
    pub fn secure(&mut self, keys: &RigKeys, resume: Option<(u16, u32)>) {
        self.security = Some(Box::new(PlantSecurity {
            driver: MacKey::new(&keys.driver),
            ecu: MacKey::new(&keys.ecu),
            plant: MacKey::new(&keys.plant),
            slave: secured::slave(resume),
            rx_cmd: SecuredReceiver::new(secured::ACTUATOR_COMMAND),
            rx_mg: SecuredReceiver::new(secured::MG_COMMAND),
            rx_drv: SecuredReceiver::new(secured::DRIVER_COMMAND),
            tx_battery: SecuredSender::new(secured::BATTERY),
            stats: PlantSecOcStats::default(),
        }));
    }

    /// What its SecOC has seen (None: not secured).
    pub fn secoc_stats(&self) -> Option<PlantSecOcStats> {
        self.security.as_ref().map(|s| s.stats())
    }

    /// The freshness master's cycle it last took (None: none, or not secured).
    pub fn secoc_cycle(&self) -> Option<(u16, u32)> {
        self.security.as_ref().and_then(|s| s.slave.latest())
    }

    /// The actuator values in force.
    pub fn actuators(&self) -> &Actuators {
        &self.act
    }

    /// The mode carried by the last ECU_ActuatorCommand the node applied
    /// (verified, E2E and ranges passed; None: none yet). A frame it refused,
    /// a forgery or a replay, never shows here.
    pub fn applied_mode(&self) -> Option<EcuActuatorCommandCmdActiveMode> {
        self.applied_mode
    }

    /// When it applied the last ECU_ActuatorCommand, ms (None: none yet).
    pub fn last_command_ms(&self) -> Option<u64> {
        self.last_cmd_ms
    }

    /// A frame from the bus.
    pub fn receive(&mut self, now_ms: u64, id: u16, data: &[u8]) {
        let (id, authentic) = match self.security.as_mut().map(|s| s.receive(id, data)) {
            None | Some(Inbound::Plain(_)) => (id, None),
            Some(Inbound::Authentic(a, raw)) => (a, Some(raw)),
            Some(Inbound::Held | Inbound::Refused(..)) => return,
        };
        let data = authentic.as_ref().map_or(data, |r| &r[..]);
        match id {
            EcuActuatorCommand::ID => {
                let Ok(m) = EcuActuatorCommand::from_bytes(data) else {
                    self.rejected += 1;
                    return;
                };
                let ok =
                    EcuActuatorCommand::SPEC.e2e.is_some_and(|c| self.rx_cmd.check(c.data_id, m.as_bytes()).is_ok())
                        && EcuActuatorCommand::SPEC.check_ranges(m.as_bytes()).is_ok();
                if !ok {
                    self.rejected += 1;
                    return;
                }
                self.act = Actuators {
                    sun_band_force_n: m.sun_band_force_cmd_n() as f64,
                    ring_band_force_n: m.ring_band_force_cmd_n() as f64,
                    throttle_pct: m.engine_throttle_cmd_pct() as f64,
                    mg_switch: mg_switch_from(m.mg_switch_cmd()),
                    lockup_force_n: m.lockup_clutch_force_cmd_n() as f64,
                    // An unknown value keeps the engine running (the safe default).
                    ignition_on: m.engine_run_cmd() != EcuActuatorCommandEngineRunCmd::Off,
                    ..Actuators::SAFE
                };
                self.last_cmd_ms = Some(now_ms);
                self.applied_mode = Some(m.cmd_active_mode());
                self.safe_defaults = false;
            }
            EcuMgCommand::ID => {
                let ok = EcuMgCommand::from_bytes(data).ok().filter(|m| {
                    EcuMgCommand::SPEC.e2e.is_some_and(|c| self.rx_mg.check(c.data_id, m.as_bytes()).is_ok())
                        && EcuMgCommand::SPEC.check_ranges(m.as_bytes()).is_ok()
                });
                match ok {
                    Some(m) => {
                        self.mg_cmd = (m.mg_current_cmd_a() as f64, m.regen_brake_torque_nm() as f64);
                        self.last_mg_ms = Some(now_ms);
                    }
                    None => self.rejected += 1,
                }
            }
            DriverCommand::ID => {
                // The hydraulic path: only the brake pedal matters here.
                let ok = DriverCommand::from_bytes(data).ok().filter(|m| {
                    DriverCommand::SPEC.e2e.is_some_and(|c| self.rx_drv.check(c.data_id, m.as_bytes()).is_ok())
                        && DriverCommand::SPEC.check_ranges(m.as_bytes()).is_ok()
                });
                match ok {
                    Some(m) => self.brake_pedal_pct = m.brake_pedal_pct() as f64,
                    None => self.rejected += 1,
                }
            }
            DriverEnvironment::ID => {
                let Ok(m) = DriverEnvironment::from_bytes(data) else {
                    self.rejected += 1;
                    return;
                };
                if DriverEnvironment::SPEC.e2e.is_some_and(|c| self.rx_env.check(c.data_id, m.as_bytes()).is_ok()) {
                    self.env =
                        Environment { grade_pct: m.road_grade_pct() as f64, wind_speed_mps: m.wind_speed_mps() as f64 };
                } else {
                    self.rejected += 1;
                }
            }
            _ => {}
        }
    }

    /// Advances the physics by one solver step (1 ms by default).
    pub fn advance(&mut self, now_ms: u64) -> Result<(), hev_plant::StepError> {
        let stale = self.last_cmd_ms.is_none_or(|t| now_ms.saturating_sub(t) > COMMAND_TIMEOUT_MS);
        if stale {
            self.act = Actuators::SAFE;
            self.safe_defaults = true;
            self.rx_cmd.reset();
        }
        let mg_stale = self.last_mg_ms.is_none_or(|t| now_ms.saturating_sub(t) > COMMAND_TIMEOUT_MS);
        if mg_stale {
            self.mg_cmd = (0.0, 0.0);
            self.rx_mg.reset();
        }
        let (act, env) = self.applied();
        self.plant.advance(&act, &env)
    }

    /// What the next step applies: the ECU's last command (or the safe
    /// defaults), its MG command, the driver's brake pedal, and the
    /// environment. With them a run can be replayed open loop (e.g. at
    /// another step length).
    pub fn applied(&self) -> (Actuators, Environment) {
        let act = Actuators {
            mg_current_cmd_a: self.mg_cmd.0,
            regen_brake_torque_nm: self.mg_cmd.1,
            brake_pedal_pct: self.brake_pedal_pct,
            ..self.act
        };
        (act, self.env)
    }

    /// The frames due at `now_ms` (a multiple of 10), each at its own DBC cycle time.
    pub fn frames_due(&mut self, now_ms: u64) -> Vec<Message> {
        let mut out = Vec::new();
        self.frames_due_into(now_ms, &mut out);
        out
    }

    /// As [`PlantNode::frames_due`], into `out` (emptied first), so that a
    /// tick need not allocate.
    pub fn frames_due_into(&mut self, now_ms: u64, out: &mut Vec<Message>) {
        out.clear();
        let s = self.plant.sample();
        let o = *self.plant.outputs();
        let due = |spec: &hev_protocol::MessageSpec| {
            spec.cycle_time_ms > 0 && now_ms.is_multiple_of(spec.cycle_time_ms as u64)
        };
        if due(PlantEngine::SPEC) {
            let mut m = PlantEngine::new();
            m.set_engine_speed_rpm_saturating((s.engine_speed_rpm) as f32);
            m.set_engine_torque_nm_saturating((s.engine_torque_nm) as f32);
            m.set_turbine_speed_rpm_saturating((s.turbine_speed_rpm) as f32);
            out.push(m.into());
        }
        if due(PlantMotorGenerator::SPEC) {
            let mut m = PlantMotorGenerator::new();
            m.set_mg_speed_rpm_saturating((s.mg_speed_rpm) as f32);
            m.set_mg_torque_nm_saturating((s.mg_torque_nm) as f32);
            m.set_mg_current_a_saturating((s.mg_current_a) as f32);
            out.push(m.into());
        }
        if due(PlantBattery::SPEC) {
            let mut m = PlantBattery::new();
            m.set_battery_voltage_v_saturating((s.battery_voltage_v) as f32);
            m.set_battery_current_a_saturating((s.battery_current_a) as f32);
            m.set_battery_soc_pct_saturating((s.soc_pct) as f32);
            out.push(m.into());
        }
        if due(PlantPsd::SPEC) {
            let mut m = PlantPsd::new();
            m.set_sun_speed_rpm_saturating((s.sun_speed_rpm) as f32);
            m.set_carrier_speed_rpm_saturating((s.carrier_speed_rpm) as f32);
            m.set_ring_speed_rpm_saturating((s.ring_speed_rpm) as f32);
            out.push(m.into());
        }
        if due(PlantVehicle::SPEC) {
            let mut m = PlantVehicle::new();
            m.set_vehicle_speed_kph_saturating((s.vehicle_speed_kph) as f32);
            m.set_wheel_speed_rear_rpm_saturating((s.rear_wheel_speed_rpm) as f32);
            m.set_wheel_speed_front_rpm_saturating((s.front_wheel_speed_rpm) as f32);
            out.push(m.into());
        }
        if due(PlantBrakes::SPEC) {
            let mut m = PlantBrakes::new();
            m.set_sun_band_torque_nm_saturating((o.sun_band_torque_nm) as f32);
            m.set_ring_band_torque_nm_saturating((o.ring_band_torque_nm) as f32);
            m.set_sun_band_force_n_saturating((s.sun_band_force_n) as f32);
            m.set_ring_band_force_n_saturating((s.ring_band_force_n) as f32);
            out.push(m.into());
        }
        if due(PlantEnergy::SPEC) {
            let mut m = PlantEnergy::new();
            m.set_fuel_rate_g_per_s_saturating((s.fuel_rate_g_per_s) as f32);
            m.set_fuel_used_g_saturating(s.fuel_used_g);
            out.push(m.into());
        }
        if due(PlantTrip::SPEC) {
            let mut m = PlantTrip::new();
            m.set_distance_m_saturating(s.distance_m);
            m.set_slip_rear_pct_saturating((s.slip_rear * 100.0) as f32);
            out.push(m.into());
        }
        if due(PlantDrive::SPEC) {
            let mut m = PlantDrive::new();
            m.set_battery_discharge_limit_a_saturating(o.battery_discharge_limit_a as f32);
            m.set_battery_charge_limit_a_saturating(o.battery_charge_limit_a as f32);
            m.set_mg_drive_limited(o.drive_limits.limited());
            m.set_mg_drive_saturated(o.drive_limits.saturated);
            m.set_mg_duty_pct_saturating((o.mg_duty * 100.0) as f32);
            m.set_service_brake_torque_nm_saturating(o.service_brake_torque_nm as f32);
            out.push(m.into());
        }
        if due(PlantStatus::SPEC) {
            let mut m = PlantStatus::new();
            m.set_sim_time_s_saturating(s.time_s);
            m.set_actuator_source(if self.safe_defaults {
                PlantStatusActuatorSource::SafeDefaults
            } else {
                PlantStatusActuatorSource::Ecu
            });
            out.push(m.into());
        }
        for m in out.iter_mut() {
            self.protect(m);
        }
        // PLANT_Battery's cryptographic PDU, after every plant frame (its ID
        // is above theirs)
        if let Some(sec) = self.security.as_mut()
            && let Some(battery) = out.iter().find(|m| m.spec().id == PlantBattery::ID)
        {
            match sec.slave.latest() {
                Some(cycle) => {
                    if let Ok(bytes) = sec.tx_battery.crypto_pdu(&sec.plant, cycle, battery.as_bytes()) {
                        let mut pdu = PlantBatteryAuth::new();
                        pdu.as_bytes_mut().copy_from_slice(&bytes);
                        out.push(pdu.into());
                    }
                }
                None => sec.stats.unsecured_sent += 1,
            }
        }
    }

    /// Counter and CRC, one alive counter per message (PLANT_* IDs are 0x300..=0x309).
    /// PLANT_Sync for lockstep tick `tick` (of 10 ms), E2E-protected: what
    /// a lockstep plant sends after its tick's frames; the ECU answers it
    /// with ECU_SyncAck once it has stepped.
    pub fn sync_message(&mut self, tick: u32) -> Message {
        let mut s = PlantSync::new();
        s.set_sync_tick_saturating(tick).set_sync_step_ms_saturating(10);
        let mut m: Message = s.into();
        m.protect(&mut self.sync_tx);
        m
    }

    fn protect(&mut self, m: &mut Message) {
        let slot = m.spec().id.wrapping_sub(PlantEngine::ID) as usize;
        if let Some(tx) = self.tx.get_mut(slot) {
            m.protect(tx);
        }
    }
}

/// The plant node on a bus, as [`hev_ecu::driver::EcuDriver`] is the ECU
/// on one: the same node whatever the bus (in-process, SocketCAN).
pub struct PlantDriver<C: Can> {
    /// The node.
    pub node: PlantNode,
    can: C,
    /// Frames the bus would not take.
    pub send_failed: u64,
    /// The frames of the tick being sent (kept, so that a tick does not
    /// allocate).
    due: Vec<Message>,
}

impl<C: Can> PlantDriver<C> {
    /// The node on a bus.
    pub fn new(node: PlantNode, can: C) -> Self {
        PlantDriver { node, can, send_failed: 0, due: Vec::new() }
    }

    /// The bus, e.g. to close it.
    pub fn can(&mut self) -> &mut C {
        &mut self.can
    }

    /// Sends one message; false if the bus refused it (counted).
    pub fn transmit(&mut self, m: &Message) -> bool {
        let ok = hev_protocol::to_frame::<C::Frame>(m).is_some_and(|f| self.can.transmit(&f).is_ok());
        if !ok {
            self.send_failed += 1;
        }
        ok
    }

    /// Sends the frames due at `now_ms`; returns how many went out.
    pub fn transmit_due(&mut self, now_ms: u64) -> u32 {
        let mut due = std::mem::take(&mut self.due);
        self.node.frames_due_into(now_ms, &mut due);
        let mut sent = 0;
        for m in &due {
            sent += self.transmit(m) as u32;
        }
        self.due = due;
        sent
    }

    /// Takes one frame off the bus into the node and returns it; None if
    /// none was waiting (or the device failed).
    pub fn receive_one(&mut self, now_ms: u64) -> Option<C::Frame> {
        let f = self.can.receive().ok()?;
        if let embedded_can::Id::Standard(id) = f.id()
            && !f.is_remote_frame()
        {
            self.node.receive(now_ms, id.as_raw(), f.data());
        }
        Some(f)
    }

    /// Takes every waiting frame; returns how many.
    pub fn receive_all(&mut self, now_ms: u64) -> u32 {
        let mut n = 0;
        while self.receive_one(now_ms).is_some() {
            n += 1;
        }
        n
    }

    /// Advances the physics one solver step, to `now_ms`.
    pub fn advance(&mut self, now_ms: u64) -> Result<(), hev_plant::StepError> {
        self.node.advance(now_ms)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Secured and synced, every plant frame the DBC has goes out on its
    /// cycle, PLANT_Battery's PDU among them; unsecured, all but the PDU.
    #[test]
    fn every_plant_frame_is_sent_at_its_dbc_cycle_time() {
        let keys = RigKeys::derived(1);
        let mut node = PlantNode::new(VehicleParams::paper(), 50.0);
        node.secure(&keys, None);
        let master = hev_protocol::secoc::FreshnessMaster::start(0).unwrap();
        let sync = secured::sync_frame(&MacKey::new(&keys.ecu), &master);
        node.receive(0, secured::SYNC_ID, sync.as_bytes());
        let mut counts = std::collections::HashMap::<u16, u64>::new();
        for t in (0..1000).step_by(10) {
            for m in node.frames_due(t) {
                *counts.entry(m.spec().id).or_default() += 1;
            }
        }
        for spec in hev_protocol::MESSAGES
            .iter()
            .filter(|s| s.transmitter == "PLANT" && s.send_type == hev_protocol::signal::SendType::Cyclic)
        {
            assert_eq!(counts.get(&spec.id).copied(), Some(1000 / spec.cycle_time_ms as u64), "{}", spec.name);
        }
        let mut plain = PlantNode::new(VehicleParams::paper(), 50.0);
        assert!((0..100).step_by(10).all(|t| plain.frames_due(t).iter().all(|m| m.spec().id != PlantBatteryAuth::ID)));
    }
}
