//! The DRIVER node: throttle, key, mode request, the MANUAL sliders, and
//! the road (grade, wind). Fed by a scenario (`hev run`, `hev plant`) or by
//! the console's keys; it sends DRIVER_Command and DRIVER_Environment on
//! their DBC cycle times, E2E-protected, on an absolute schedule; secured
//! ([`DriverNode::secure`], #31), each DRIVER_Command followed by its SecOC
//! PDU, with the freshness taken from the ECU's sync.
use hev_protocol::Message;
use hev_protocol::e2e::E2eSender;
use hev_protocol::messages::*;
use hev_protocol::secoc::{FreshnessSlave, MacKey};
use hev_protocol::secured::{self, RigKeys, SecuredSender};

use crate::scenario::Scenario;

/// What the driver sets.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriverInputs {
    /// Throttle pedal.
    pub throttle_pct: f32,
    /// Brake pedal.
    pub brake_pct: f32,
    /// Mode request.
    pub request: DriverCommandModeRequest,
    /// Key.
    pub key_on: bool,
    /// MANUAL: sun band slider.
    pub sun_band_force_n: f32,
    /// MANUAL: ring band slider.
    pub ring_band_force_n: f32,
    /// MANUAL: MG switch.
    pub mg_switch: DriverCommandManualMgSwitch,
    /// Road grade.
    pub grade_pct: f32,
    /// Tail wind.
    pub wind_speed_mps: f32,
}

impl Default for DriverInputs {
    /// Key on, AUTO, foot off the pedal, sliders released, flat and calm.
    fn default() -> Self {
        DriverInputs {
            throttle_pct: 0.0,
            brake_pct: 0.0,
            request: DriverCommandModeRequest::Auto,
            key_on: true,
            sun_band_force_n: 0.0,
            ring_band_force_n: 0.0,
            mg_switch: DriverCommandManualMgSwitch::Grounded,
            grade_pct: 0.0,
            wind_speed_mps: 0.0,
        }
    }
}

impl DriverInputs {
    /// What a scenario's driver does at `t_s`.
    pub fn from_scenario(sc: &Scenario, t_s: f64) -> Self {
        DriverInputs {
            throttle_pct: sc.throttle_at(t_s) as f32,
            brake_pct: sc.brake_at(t_s) as f32,
            request: sc.mode_request(),
            grade_pct: sc.grade_pct as f32,
            wind_speed_mps: sc.wind_speed_mps as f32,
            ..DriverInputs::default()
        }
    }
}

/// The node: one alive counter per message, and when each is next due.
#[derive(Clone, Debug, Default)]
pub struct DriverNode {
    tx_command: E2eSender,
    tx_environment: E2eSender,
    next_command_ms: u64,
    next_environment_ms: u64,
    security: Option<Box<DriverSecurity>>,
}

/// The driver's SecOC: its key, the ECU's (for the sync), its view of the
/// freshness master, DRIVER_Command's sender.
#[derive(Clone, Debug)]
struct DriverSecurity {
    driver: MacKey,
    ecu: MacKey,
    slave: FreshnessSlave,
    tx: SecuredSender,
    /// DRIVER_Commands sent without a PDU (no sync taken yet).
    unsecured_sent: u32,
}

/// The next due time of an absolute schedule: one period on, or from now
/// if more than a period was missed (no burst after a stall).
fn next_due(due_ms: u64, now_ms: u64, period_ms: u64) -> u64 {
    let next = due_ms + period_ms;
    if next <= now_ms { now_ms + period_ms } else { next }
}

impl DriverNode {
    /// A node whose first frames are due at time 0.
    pub fn new() -> Self {
        DriverNode::default()
    }

    /// Secures DRIVER_Command with a rig's keys: its PDU follows it once the
    /// node has taken the ECU's sync (`resume`: as the plant's).
    pub fn secure(&mut self, keys: &RigKeys, resume: Option<(u16, u32)>) {
        self.security = Some(Box::new(DriverSecurity {
            driver: MacKey::new(&keys.driver),
            ecu: MacKey::new(&keys.ecu),
            slave: secured::slave(resume),
            tx: SecuredSender::new(secured::DRIVER_COMMAND),
            unsecured_sent: 0,
        }));
    }

    /// A frame off the bus: the node reads the ECU's sync only.
    pub fn receive(&mut self, id: u16, data: &[u8]) {
        if let Some(s) = self.security.as_mut()
            && id == secured::SYNC_ID
        {
            let _ = s.slave.take_sync(&s.ecu, data); // a refused sync changes nothing
        }
    }

    /// DRIVER_Commands sent without their PDU (None: not secured).
    pub fn unsecured_sent(&self) -> Option<u32> {
        self.security.as_ref().map(|s| s.unsecured_sent)
    }

    /// The frames due at `now_ms` with these inputs, each on its DBC cycle.
    pub fn frames_due(&mut self, now_ms: u64, i: &DriverInputs) -> heapless::Vec<Message, 3> {
        let mut out = heapless::Vec::new();
        if now_ms >= self.next_command_ms {
            let period = DriverCommand::SPEC.cycle_time_ms as u64;
            self.next_command_ms = next_due(self.next_command_ms, now_ms, period);
            let mut m = DriverCommand::new();
            m.set_throttle_pedal_pct_saturating(i.throttle_pct)
                .set_mode_request(i.request)
                .set_key_on(if i.key_on { DriverCommandKeyOn::On } else { DriverCommandKeyOn::Off })
                .set_manual_sun_band_force_n_saturating(i.sun_band_force_n)
                .set_manual_ring_band_force_n_saturating(i.ring_band_force_n)
                .set_manual_mg_switch(i.mg_switch)
                .set_brake_pedal_pct_saturating(i.brake_pct);
            let mut msg: Message = m.into();
            msg.protect(&mut self.tx_command);
            let auth = self.security.as_mut().and_then(|s| match s.slave.latest() {
                Some(cycle) => s.tx.crypto_pdu(&s.driver, cycle, msg.as_bytes()).ok(),
                None => {
                    s.unsecured_sent += 1;
                    None
                }
            });
            let _ = out.push(msg); // capacity 3: room for all
            if let Some(bytes) = auth {
                let mut pdu = DriverCommandAuth::new();
                pdu.as_bytes_mut().copy_from_slice(&bytes);
                let _ = out.push(pdu.into());
            }
        }
        if now_ms >= self.next_environment_ms {
            let period = DriverEnvironment::SPEC.cycle_time_ms as u64;
            self.next_environment_ms = next_due(self.next_environment_ms, now_ms, period);
            let mut m = DriverEnvironment::new();
            m.set_road_grade_pct_saturating(i.grade_pct).set_wind_speed_mps_saturating(i.wind_speed_mps);
            let mut msg: Message = m.into();
            msg.protect(&mut self.tx_environment);
            let _ = out.push(msg);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_go_out_on_their_dbc_cycles_without_bursts_after_a_stall() {
        let mut node = DriverNode::new();
        let i = DriverInputs::default();
        let mut cmd = 0;
        let mut env = 0;
        for t in (0..1000).step_by(10) {
            for m in node.frames_due(t, &i) {
                match m.spec().id {
                    DriverCommand::ID => cmd += 1,
                    DriverEnvironment::ID => env += 1,
                    _ => unreachable!(),
                }
            }
        }
        assert_eq!(cmd, 1000 / DriverCommand::SPEC.cycle_time_ms as u32);
        assert_eq!(env, 1000 / DriverEnvironment::SPEC.cycle_time_ms as u32);
        // a 500 ms stall: one frame each, then the schedule goes on from there
        assert_eq!(node.frames_due(1500, &i).len(), 2);
        assert_eq!(node.frames_due(1505, &i).len(), 0);
    }
}
