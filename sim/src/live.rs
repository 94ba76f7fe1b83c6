//! The in-process rig paced on the wall clock, as a bus for a live node
//! (the console): the ECU core and the plant in this process, a node's
//! port onto their bus. Receiving catches the rig up with the wall clock
//! (at most 1 s at once).
use std::time::Instant;

use embedded_can::nb::Can;
use hev_plant::VehicleParams;

use crate::SimError;
use crate::bus::{BusFrame, Port};
use crate::closed_loop::Rig;

/// The rig and a port onto its bus, on the wall clock.
pub struct InProcessBus {
    rig: Rig,
    port: Port,
    start: Instant,
}

impl InProcessBus {
    /// Starts the rig (car at rest, engine at idle).
    pub fn new(params: &VehicleParams, initial_soc_pct: f64) -> Result<Self, SimError> {
        let rig = Rig::new(params, initial_soc_pct)?;
        let port = rig.port();
        Ok(InProcessBus { rig, port, start: Instant::now() })
    }
}

impl Can for InProcessBus {
    type Frame = BusFrame;
    type Error = SimError;

    fn transmit(&mut self, frame: &BusFrame) -> nb::Result<Option<BusFrame>, SimError> {
        // the rig's queues are sized for a tick; an overrun loses a frame for
        // that node, as on a bus
        let _ = self.port.transmit(frame);
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<BusFrame, SimError> {
        let now_ms = self.start.elapsed().as_millis() as u64;
        for _ in 0..100 {
            if let Ok(f) = self.port.receive() {
                return Ok(f);
            }
            if self.rig.time_ms() + 10 > now_ms {
                break;
            }
            self.rig.tick(None).map_err(nb::Error::Other)?;
        }
        self.port.receive().map_err(|_| nb::Error::WouldBlock)
    }
}
