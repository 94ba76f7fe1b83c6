//! Frames out: SecOC's sync when due, each step's ECU_ActuatorCommand and
//! ECU_MgCommand (each followed by its cryptographic PDU when provisioned),
//! every tenth ECU_Status, and the lockstep answer last; each E2E-protected
//! by its own sender.
use hev_protocol::Message;
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::{EcuActuatorCommand, EcuActuatorCommandEngineRunCmd, EcuMgCommand, EcuStatus, EcuSyncAck};

use crate::faults::Dtc;
use crate::{Ecu, MgSwitch};

/// Frames one step sends.
pub type Outbox = heapless::Vec<Message, 8>;

/// One E2E sender (alive counter) per message the ECU sends.
pub(crate) struct Senders {
    cmd: E2eSender,
    status: E2eSender,
    sync: E2eSender,
    mg: E2eSender,
}

impl Senders {
    pub(crate) const fn new() -> Self {
        Senders { cmd: E2eSender::new(), status: E2eSender::new(), sync: E2eSender::new(), mg: E2eSender::new() }
    }
}

impl Ecu {
    pub(crate) fn outbox(&mut self, now_ms: u32) -> Outbox {
        let mut out = Outbox::new();
        // 0x28 CommunicationControl: a tester switched the normal messages off
        if !self.diag.tx_enabled() {
            return out;
        }
        // the freshness master's sync first: a slave takes it before the
        // cryptographic PDUs it builds values for
        let secured = self.secoc_provisioned();
        if secured && let Some(sync) = self.secoc_sync_due(now_ms) {
            let _ = out.push(sync);
        }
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
        m.set_cmd_active_mode(self.decision.mode.command());
        let mut msg = Message::from(m);
        msg.protect(&mut self.tx.cmd);
        let auth = if secured { self.secoc_crypto_pdu(&msg) } else { None };
        let _ = out.push(msg);
        if let Some(a) = auth {
            let _ = out.push(a);
        }
        let mut g = EcuMgCommand::new();
        g.set_mg_current_cmd_a_saturating(if c.mg_switch == MgSwitch::Grounded { 0.0 } else { c.mg_current_a });
        g.set_regen_brake_torque_nm_saturating(0);
        let mut msg = Message::from(g);
        msg.protect(&mut self.tx.mg);
        let auth = if secured { self.secoc_crypto_pdu(&msg) } else { None };
        let _ = out.push(msg);
        if let Some(a) = auth {
            let _ = out.push(a);
        }
        let status_every = (EcuStatus::SPEC.cycle_time_ms as u32 / self.cal.task_period_ms.max(1) as u32).max(1);
        if self.schedule.step_count % status_every == 1 || status_every == 1 {
            let _ = out.push(self.status_message());
        }
        // The lockstep answer goes last: the plant integrates once it has
        // it, so every frame of this step must be on the bus before it.
        if let Some(tick) = self.inputs.sync_tick.take() {
            let mut a = EcuSyncAck::new();
            a.set_sync_tick_echo_saturating(tick);
            let mut msg = Message::from(a);
            msg.protect(&mut self.tx.sync);
            let _ = out.push(msg);
        }
        out
    }

    fn status_message(&mut self) -> Message {
        let f = &self.faults;
        let mut s = EcuStatus::new();
        s.set_active_mode(self.decision.mode.status());
        s.set_mil_on(f.any_active());
        s.set_fault_driver_timeout(f.is_active(Dtc::DriverTimeout));
        s.set_fault_driver_e2e(f.is_active(Dtc::DriverE2e));
        s.set_fault_plant_timeout(f.is_active(Dtc::PlantTimeout));
        s.set_fault_plant_e2e(f.is_active(Dtc::PlantE2e));
        s.set_fault_engine_overspeed(f.is_active(Dtc::EngineOverspeed));
        s.set_fault_calibration(f.is_active(Dtc::CalibrationInvalid));
        s.set_fault_request_rejected(self.decision.request_rejected);
        s.set_fault_deadline_miss(f.is_active(Dtc::DeadlineMiss));
        s.set_fault_mg_drive_limit(f.is_active(Dtc::MgDriveLimit));
        s.set_fault_mg_overspeed(f.is_active(Dtc::MgOverspeed));
        s.set_dtc_count_saturating(f.records.len().min(255) as u8);
        s.set_deadline_miss_count_saturating(self.schedule.deadline_misses.min(255) as u8);
        s.set_soc_target_pct_saturating(self.cal.soc_target_pct);
        s.set_rx_overrun_count_saturating(self.inputs.rx_overruns.min(255) as u8);
        let mut msg = Message::from(s);
        msg.protect(&mut self.tx.status);
        msg
    }
}
