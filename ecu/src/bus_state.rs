//! The CAN controller's state as the board reports it (ISO 11898-1:2015,
//! 12.1.4, fault confinement): error-active, error-passive, bus-off. In
//! bus-off the controller takes no part in the bus; the ECU then sends
//! nothing (the driver drops its frames, counted), sets `CanBusOff`
//! (U0001-88: high-speed CAN bus off, SAE J2012-DA's failure type 0x88),
//! and, once the controller has recovered (ISO 11898-1: 128 occurrences of
//! 11 recessive bits; Linux's `restart-ms`), transmits again and heals the
//! DTC. Meanwhile it hears nothing either: its inputs time out and it goes
//! to the safe state, and the plant, without the ECU's commands, applies
//! its safe defaults through its own timeout.
use crate::Ecu;
use crate::faults::Dtc;

/// The CAN controller's fault confinement state.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ControllerState {
    /// Both error counters below 128: the node sends active error flags.
    #[default]
    ErrorActive,
    /// An error counter at 128 or more: passive error flags, a suspend
    /// between its transmissions; it still sends and receives.
    ErrorPassive,
    /// The transmit error counter above 255: off the bus until recovery.
    BusOff,
}

impl Ecu {
    /// The board's report of its CAN controller's state at `now_ms`.
    pub fn set_controller_state(&mut self, state: ControllerState, now_ms: u32) {
        let was = self.controller;
        self.controller = state;
        match state {
            ControllerState::BusOff if was != ControllerState::BusOff => {
                self.bus_off_count = self.bus_off_count.saturating_add(1);
                self.set_dtc(Dtc::CanBusOff, now_ms, 0);
            }
            ControllerState::ErrorActive | ControllerState::ErrorPassive if was == ControllerState::BusOff => {
                self.heal_dtc(Dtc::CanBusOff);
            }
            _ => {}
        }
    }

    /// The controller's state last reported.
    pub fn controller_state(&self) -> ControllerState {
        self.controller
    }

    /// Whether the controller may send: not in bus-off.
    pub fn may_transmit(&self) -> bool {
        self.controller != ControllerState::BusOff
    }

    /// Times the controller went bus-off since power-up.
    pub fn bus_off_count(&self) -> u32 {
        self.bus_off_count
    }
}
