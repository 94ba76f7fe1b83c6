//! The ECU's CAN controller on this board: SLCAN over UART0, as an
//! `embedded_can::nb::Can`. Bounded: one line of [`MAX_LINE`] bytes in,
//! one out; malformed, overlong and cut-short lines are discarded and
//! counted ([`SlcanCan::discarded`]).
use embedded_can::ErrorKind;
use hev_protocol::slcan::{self, Line, LineDecoder, MAX_LINE, SlcanFrame};

use crate::board::Uart0;

/// Polls of a full transmitter before a byte is given up.
const TX_SPINS: u32 = 100_000;

/// Why a frame could not be sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlcanError {
    /// The channel is closed (no `O` yet): frames are not sent.
    Closed,
    /// The UART did not take a byte in time.
    TxTimeout,
}

impl embedded_can::Error for SlcanError {
    fn kind(&self) -> ErrorKind {
        ErrorKind::Other
    }
}

/// SLCAN on a UART.
pub struct SlcanCan {
    uart: Uart0,
    rx: LineDecoder,
    open: bool,
    tx_dropped: u32,
    last_report_step: u32,
}

impl SlcanCan {
    /// The link, closed until the host sends `O`.
    pub fn new(uart: Uart0) -> Self {
        SlcanCan { uart, rx: LineDecoder::new(), open: false, tx_dropped: 0, last_report_step: u32::MAX }
    }

    /// Lines discarded so far.
    pub fn discarded(&self) -> u32 {
        self.rx.discarded
    }

    /// Frames not sent (channel closed, transmitter stuck).
    pub fn tx_dropped(&self) -> u32 {
        self.tx_dropped
    }

    /// Whether a line is under way (a byte came in and more may follow).
    pub fn rx_waiting(&self) -> bool {
        self.rx.pending() > 0
    }

    /// Whether the status line for `step` was printed already (once per step).
    pub fn reported_at(&mut self, step: u32) -> bool {
        let done = self.last_report_step == step;
        self.last_report_step = step;
        done
    }

    fn send(&mut self, bytes: &[u8]) -> bool {
        bytes.iter().all(|b| self.uart.write(*b, TX_SPINS))
    }

    /// Answers a command as a Lawicel adapter does: `\r` for OK, BEL for an error.
    fn answer(&mut self, cmd: u8, arg: Option<u8>) {
        let reply: &[u8] = match (cmd, arg) {
            (b'V', _) => b"V0101\r",
            (b'N', _) => b"NHEV1\r",
            (b'F', _) => b"F00\r",
            _ => {
                if self.command(cmd, arg) {
                    b"\r"
                } else {
                    b"\x07"
                }
            }
        };
        self.send(reply);
    }

    fn command(&mut self, cmd: u8, arg: Option<u8>) -> bool {
        match (cmd, arg) {
            (b'O', _) => {
                self.open = true;
                true
            }
            (b'C', _) => {
                self.open = false;
                true
            }
            (b'S', Some(n)) => n <= 8,
            (b'Z', Some(n)) => n <= 1,
            _ => false,
        }
    }
}

impl embedded_can::nb::Can for SlcanCan {
    type Frame = SlcanFrame;
    type Error = SlcanError;

    fn transmit(&mut self, frame: &SlcanFrame) -> nb::Result<Option<SlcanFrame>, SlcanError> {
        if !self.open {
            self.tx_dropped = self.tx_dropped.saturating_add(1);
            return Err(nb::Error::Other(SlcanError::Closed));
        }
        let mut line = [0u8; MAX_LINE];
        let n = slcan::encode(frame, &mut line);
        if self.send(&line[..n]) {
            Ok(None)
        } else {
            self.tx_dropped = self.tx_dropped.saturating_add(1);
            Err(nb::Error::Other(SlcanError::TxTimeout))
        }
    }

    fn receive(&mut self) -> nb::Result<SlcanFrame, SlcanError> {
        while let Some(b) = self.uart.read() {
            let discarded = self.rx.discarded;
            match self.rx.push(b) {
                Some(Line::Frame(f)) if self.open => return Ok(f),
                Some(Line::Frame(_)) => {}
                Some(Line::Command(c, arg)) => self.answer(c, arg),
                // A line refused: BEL, as an adapter answers what it cannot parse.
                None if self.rx.discarded != discarded => {
                    self.send(b"\x07");
                }
                None => {}
            }
        }
        Err(nb::Error::WouldBlock)
    }
}
