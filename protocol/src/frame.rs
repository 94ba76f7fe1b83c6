//! A classic CAN frame that any bus of the rig can carry.
use embedded_can::{Frame, Id};

/// A classic CAN frame (up to 8 bytes, data or remote), as the in-process
/// bus and SLCAN carry it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CanFrame {
    id: Id,
    dlc: u8,
    data: [u8; 8],
    remote: bool,
}

impl CanFrame {
    /// The ID's number (11 or 29 bits).
    pub fn raw_id(&self) -> u32 {
        crate::id_raw(self.id)
    }

    /// Whether the ID is 29-bit.
    pub fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }
}

impl Frame for CanFrame {
    fn new(id: impl Into<Id>, data: &[u8]) -> Option<Self> {
        if data.len() > 8 {
            return None;
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Some(CanFrame { id: id.into(), dlc: data.len() as u8, data: d, remote: false })
    }

    fn new_remote(id: impl Into<Id>, dlc: usize) -> Option<Self> {
        (dlc <= 8).then(|| CanFrame { id: id.into(), dlc: dlc as u8, data: [0; 8], remote: true })
    }

    fn is_extended(&self) -> bool {
        matches!(self.id, Id::Extended(_))
    }

    fn is_remote_frame(&self) -> bool {
        self.remote
    }

    fn id(&self) -> Id {
        self.id
    }

    fn dlc(&self) -> usize {
        self.dlc as usize
    }

    fn data(&self) -> &[u8] {
        if self.remote { &[] } else { &self.data[..self.dlc as usize] }
    }
}
