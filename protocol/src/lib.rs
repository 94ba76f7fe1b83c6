//! The HEV rig's CAN protocol: every frame of `dbc/hev.dbc`, generated at
//! build time, with AUTOSAR E2E Profile 11 protection.
//!
//! Layers, as in smoltcp's `wire/`: nothing here does I/O.
//! - [`signal`]: the one generic bit codec, driven by the DBC's tables;
//! - [`messages`] (generated): a typed struct per message, a getter and a
//!   range-checked setter per signal, a [`messages::Message`] enum over all;
//! - [`e2e`]: CRC and alive counter, sender and receiver;
//! - [`decode_frame`]/[`to_frame`]: to and from any [`embedded_can::Frame`].
#![no_std]
#![deny(unsafe_code)]
#![warn(missing_docs)]

pub mod busload;
pub mod e2e;
mod frame;
pub mod secoc;
pub mod secured;
pub mod signal;
pub mod slcan;

pub use frame::CanFrame;

/// The generated messages of `dbc/hev.dbc`.
#[allow(missing_docs, clippy::all)]
pub mod messages {
    use crate::DecodeError;
    use crate::e2e::E2eConfig;
    use crate::signal::{MessageSpec, SendType, SignalCodec, SignalError, SignalLimits, SignalSpec};
    include!(concat!(env!("OUT_DIR"), "/messages.rs"));
}

pub use embedded_can;
use embedded_can::{Frame, Id};
pub use messages::{MESSAGES, Message};
pub use signal::{MessageSpec, SignalError, SignalSpec};

/// Why bytes on the bus are not a frame of this DBC.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// No message of the DBC has this 11-bit ID.
    UnknownId(u32),
    /// A 29-bit ID: this bus uses 11-bit IDs only (also when the number
    /// matches one of ours).
    ExtendedId(u32),
    /// A remote frame: this bus never requests data.
    RemoteFrame(u32),
    /// The payload length is not the message's DLC.
    Dlc {
        /// Message name.
        message: &'static str,
        /// DLC in the DBC.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
}

impl core::fmt::Display for DecodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            DecodeError::UnknownId(id) => write!(f, "unknown ID {id:#05x}"),
            DecodeError::ExtendedId(id) => write!(f, "extended ID {id:#010x} on an 11-bit bus"),
            DecodeError::RemoteFrame(id) => write!(f, "remote frame for ID {id:#x}"),
            DecodeError::Dlc { message, expected, got } => {
                write!(f, "{message}: {got} data bytes, the DBC says {expected}")
            }
        }
    }
}

/// The messages a node reads, by the DBC's receivers: what its acceptance
/// filters let through.
pub fn received_by(node: &str) -> impl Iterator<Item = &'static MessageSpec> + '_ {
    MESSAGES.iter().copied().filter(move |m| m.receivers.contains(&node))
}

/// The raw number of an ID.
pub fn id_raw(id: Id) -> u32 {
    match id {
        Id::Standard(s) => s.as_raw() as u32,
        Id::Extended(e) => e.as_raw(),
    }
}

/// Decodes any `embedded_can` frame (length, ID kind, remote flag checked;
/// E2E and ranges are the receiver's business).
pub fn decode_frame<F: Frame>(frame: &F) -> Result<Message, DecodeError> {
    match frame.id() {
        Id::Extended(e) => Err(DecodeError::ExtendedId(e.as_raw())),
        Id::Standard(s) if frame.is_remote_frame() => Err(DecodeError::RemoteFrame(s.as_raw() as u32)),
        Id::Standard(s) => Message::decode_standard(s.as_raw(), frame.data()),
    }
}

/// The message as a frame of any `embedded_can` type (`None` only if that
/// type refuses an 11-bit, 8-byte data frame).
pub fn to_frame<F: Frame>(msg: &Message) -> Option<F> {
    let id = embedded_can::StandardId::new(msg.id())?;
    F::new(id, msg.as_bytes())
}

impl Message {
    /// Writes the next alive counter and the CRC (no-op for a message
    /// without E2E).
    pub fn protect(&mut self, sender: &mut e2e::E2eSender) {
        if let Some(cfg) = self.e2e() {
            sender.protect(cfg.data_id, self.as_bytes_mut());
        }
    }

    /// The payload, for E2E protection.
    pub fn as_bytes_mut(&mut self) -> &mut [u8; 8] {
        // `as_bytes` on each variant is generated; reach the same bytes mutably
        // through the generated per-message accessor.
        messages::bytes_mut(self)
    }
}
