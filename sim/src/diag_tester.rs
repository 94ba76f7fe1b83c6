//! A diagnostic tester on the in-process bus: UDS requests to the ECU over
//! ISO-TP (the tester's end of the connection is `hev_ecu::isotp`, with
//! the IDs swapped: requests out on 0x7E0, responses in on 0x7E8), tick by
//! tick of a [`Rig`], on its simulated clock. What a test script or a
//! scenario uses where `hev diag` uses a SocketCAN interface.
use embedded_can::Frame as _;
use embedded_can::nb::Can;
use hev_ecu::diag::{REQUEST_ID, RESPONSE_ID};
use hev_ecu::isotp::{self, Indication, IsoTp};

use crate::SimError;
use crate::bus::{BusFrame, Port, standard_frame};
use crate::closed_loop::Rig;
use crate::driver_node::DriverInputs;

/// Why a request got no response.
#[derive(Debug, thiserror::Error)]
pub enum TesterError {
    /// The rig failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// No response in time (P2*: the simulated time given).
    #[error("no response to {sid:#04x} within {ms} ms of simulated time")]
    Timeout {
        /// The request's service.
        sid: u8,
        /// How long it waited.
        ms: u64,
    },
    /// The transport failed (N_Bs, N_Cr, a wrong SN, an overflow).
    #[error("ISO-TP: {0:?}")]
    Transport(isotp::TpError),
    /// The request could not be sent (empty, or longer than 4095 bytes).
    #[error("request of {0} bytes cannot be sent")]
    Request(usize),
}

/// A tester on one of the rig's ports.
pub struct DiagTester {
    port: Port,
    tp: IsoTp<{ isotp::MAX_MESSAGE }>,
}

impl DiagTester {
    /// A tester on `port` (from [`Rig::port`]), asking for `cfg`'s flow
    /// control (block size, STmin) when the ECU sends it a long response.
    pub fn new(port: Port, cfg: isotp::Config) -> Self {
        DiagTester { port, tp: IsoTp::new(cfg) }
    }

    /// Sends `request` physically and runs the rig until its response has
    /// come, at most `timeout_ms` of simulated time; `driver`: the DRIVER
    /// node's inputs meanwhile (None: another node drives). A request with
    /// no response (the positive response suppressed) times out.
    pub fn request<E: Can<Frame = BusFrame> + hev_ecu::driver::CanController>(
        &mut self,
        rig: &mut Rig<E>,
        request: &[u8],
        driver: Option<&DriverInputs>,
        timeout_ms: u64,
    ) -> Result<Vec<u8>, TesterError> {
        self.tp.send(request).map_err(|_| TesterError::Request(request.len()))?;
        // what crossed the bus before the request is not the tester's (and
        // a full queue would lose the response)
        while !matches!(self.port.receive(), Err(nb::Error::WouldBlock)) {}
        let end = rig.time_ms() + timeout_ms;
        while rig.time_ms() < end {
            let now_us = rig.time_ms() * 1000;
            while let Some(f) = self.tp.poll(now_us) {
                if let Some(frame) = standard_frame(REQUEST_ID, &f) {
                    let _ = self.port.transmit(&frame);
                }
            }
            rig.tick(driver)?;
            let now_us = rig.time_ms() * 1000;
            loop {
                let f = match self.port.receive() {
                    Ok(f) => f,
                    // an overrun is reported once; the frames go on
                    Err(nb::Error::Other(_)) => continue,
                    Err(nb::Error::WouldBlock) => break,
                };
                if !matches!(f.id(), embedded_can::Id::Standard(s) if s.as_raw() == RESPONSE_ID) {
                    continue;
                }
                match self.tp.on_frame(now_us, f.data(), false) {
                    Some(Indication::Message) => {
                        let r = self.tp.message().to_vec();
                        // 0x78 responsePending: the answer is still to come
                        if r.len() == 3 && r[0] == 0x7F && r[2] == 0x78 {
                            continue;
                        }
                        return Ok(r);
                    }
                    Some(Indication::RxFailed(e) | Indication::TxFailed(e)) => return Err(TesterError::Transport(e)),
                    None => {}
                }
            }
            if let Some(Indication::RxFailed(e) | Indication::TxFailed(e)) = self.tp.check_timeouts(now_us) {
                return Err(TesterError::Transport(e));
            }
        }
        Err(TesterError::Timeout { sid: request.first().copied().unwrap_or(0), ms: timeout_ms })
    }
}
