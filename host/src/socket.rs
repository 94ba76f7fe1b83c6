//! The SocketCAN adapter: a node's end of a Linux CAN interface (vcan0,
//! can0) as an [`embedded_can::nb::Can`], set up as a controller's CAN
//! peripheral would be:
//! - **acceptance filters** (`CAN_RAW_FILTER`) for exactly the IDs the node
//!   reads, from the DBC's receivers, as a chip's filter banks would be, so
//!   foreign traffic never reaches its receive queue;
//! - a **sized receive buffer** (`SO_RCVBUF`);
//! - **kernel drop counts** (`SO_RXQ_OVFL`): the count the kernel attaches
//!   to every frame read is kept;
//! - **batches**: what is waiting is read with one `recvmmsg`, and a corked
//!   adapter sends a tick's frames with one `sendmmsg` (one system call and
//!   one wake-up of the reader per batch, not one per frame).
#![allow(unsafe_code)]
use std::os::fd::AsRawFd;
use std::time::Duration;

use embedded_can::nb::Can;
use socketcan::{CanFilter, CanFrame, CanSocket, Socket, SocketOptions};

/// What opening or using an interface refused.
#[derive(Debug, thiserror::Error)]
pub enum SocketError {
    /// The interface does not exist.
    #[error(
        "cannot open CAN interface {iface}: {source}. To make a virtual bus: `sudo modprobe vcan; sudo ip link add dev {iface} type vcan; sudo ip link set {iface} up` (or run through ci/vcan-vm where the kernel has no CAN); a real one at 500 kbit/s: `sudo ip link set {iface} up type can bitrate 500000`"
    )]
    Open {
        /// The interface.
        iface: String,
        /// The kernel's words.
        source: std::io::Error,
    },
    /// A socket option was refused.
    #[error("{iface}: cannot set {what}: {source}")]
    Option {
        /// The interface.
        iface: String,
        /// Which option.
        what: &'static str,
        /// The kernel's words.
        source: std::io::Error,
    },
}

/// Which frames reach the node.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Accept {
    /// Only the IDs the DBC lists this node as a receiver of (its filters).
    Node(&'static str),
    /// The node's IDs and these too (e.g. the plant records DRIVER_Command
    /// in its trace, though it does not read it).
    NodeAnd(&'static str, &'static [u16]),
    /// Only these IDs.
    Ids(&'static [u16]),
    /// Everything (a monitor).
    All,
}

/// How a read waits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Wait {
    /// Never: `WouldBlock` when the queue is empty.
    NonBlocking,
    /// Up to this long for a frame, then `WouldBlock`.
    Timeout(Duration),
}

/// Receive buffer the adapter asks for: room for about 2 s of this bus's
/// traffic (some 1,200 frames a second) at the kernel's per-frame cost.
pub const RECEIVE_BUFFER_BYTES: i32 = 1 << 20;

/// Frames one `recvmmsg` or `sendmmsg` carries at most.
pub const BATCH: usize = 32;

/// A node's end of a SocketCAN interface.
pub struct SocketBus {
    socket: CanSocket,
    iface: String,
    ids: Vec<u16>,
    /// The kernel's cumulative count of frames this socket lost.
    drops: u32,
    /// The count last reported as an overrun.
    reported_drops: u32,
    /// A frame read together with a new drop count: delivered after the
    /// overrun is reported.
    held: Option<CanFrame>,
    /// Frames read in the last batch and not yet taken, each with the
    /// kernel's drop count when it was read.
    inbox: std::collections::VecDeque<(CanFrame, u32)>,
    /// While corked, what `transmit` was given, for one `sendmmsg`.
    outbox: Option<Vec<CanFrame>>,
    /// System calls on the socket: reads and sends.
    calls: u64,
    /// The controller's state as its error frames tell it.
    controller: hev_ecu::ControllerState,
    /// Error frames read.
    error_frames: u64,
}

// linux/can/error.h: the classes in an error frame's ID ...
const CAN_ERR_CRTL: u32 = 0x0000_0004;
const CAN_ERR_BUSOFF: u32 = 0x0000_0040;
const CAN_ERR_RESTARTED: u32 = 0x0000_0100;
// ... and CAN_ERR_CRTL's details in data[1]
const CAN_ERR_CRTL_RX_PASSIVE: u8 = 0x10;
const CAN_ERR_CRTL_TX_PASSIVE: u8 = 0x20;
const CAN_ERR_CRTL_ACTIVE: u8 = 0x40;

/// The error classes the socket asks the kernel for (CAN_RAW_ERR_FILTER):
/// the controller's state changes, bus-off and its restart.
pub const ERROR_MASK: u32 = CAN_ERR_CRTL | CAN_ERR_BUSOFF | CAN_ERR_RESTARTED;

/// The controller's state after an error frame of `class` (its ID's error
/// bits) and `data` (linux/can/error.h): bus-off (CAN_ERR_BUSOFF), back to
/// error-active on a restart (CAN_ERR_RESTARTED: `ip link set ... restart`
/// or `restart-ms`) or CAN_ERR_CRTL_ACTIVE, error-passive on
/// CAN_ERR_CRTL_{RX,TX}_PASSIVE; anything else leaves it as it was.
pub fn controller_state_after(state: hev_ecu::ControllerState, class: u32, data: &[u8]) -> hev_ecu::ControllerState {
    use hev_ecu::ControllerState::*;
    let crtl = if class & CAN_ERR_CRTL != 0 { data.get(1).copied().unwrap_or(0) } else { 0 };
    if class & CAN_ERR_BUSOFF != 0 {
        BusOff
    } else if class & CAN_ERR_RESTARTED != 0 || crtl & CAN_ERR_CRTL_ACTIVE != 0 {
        ErrorActive
    } else if crtl & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE) != 0 && state != BusOff {
        ErrorPassive
    } else {
        state
    }
}

/// What [`SocketBus::uncork`] sent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Flushed {
    /// Frames the kernel took.
    pub sent: usize,
    /// Frames it refused (a full queue after every retry, or an error).
    pub failed: usize,
}

/// What the adapter's receive and transmit report, as a CAN controller
/// would: frames lost to a full receive queue, or a socket error.
#[derive(Debug)]
pub enum BusError {
    /// The kernel dropped frames for this socket since the last report.
    Overrun {
        /// How many.
        lost: u32,
    },
    /// The socket failed.
    Socket(socketcan::Error),
}

impl embedded_can::Error for BusError {
    fn kind(&self) -> embedded_can::ErrorKind {
        match self {
            BusError::Overrun { .. } => embedded_can::ErrorKind::Overrun,
            BusError::Socket(e) => e.kind(),
        }
    }
}

impl SocketBus {
    /// Opens `iface` with the node's filters, the sized receive buffer and
    /// drop counting.
    pub fn open(iface: &str, accept: Accept, wait: Wait) -> Result<Self, SocketError> {
        let socket = CanSocket::open(iface).map_err(|source| SocketError::Open { iface: iface.to_string(), source })?;
        let opt = |what: &'static str| {
            let iface = iface.to_string();
            move |source| SocketError::Option { iface, what, source }
        };
        let ids: Vec<u16> = match accept {
            Accept::Node(node) => hev_protocol::received_by(node).map(|m| m.id).collect(),
            Accept::NodeAnd(node, also) => {
                let mut v: Vec<u16> =
                    hev_protocol::received_by(node).map(|m| m.id).chain(also.iter().copied()).collect();
                v.sort_unstable();
                v.dedup();
                v
            }
            Accept::Ids(ids) => ids.to_vec(),
            Accept::All => Vec::new(),
        };
        if accept != Accept::All {
            // 11-bit data frames with exactly these IDs: the mask covers the
            // ID, the extended-frame and the remote-request bits.
            let mask = libc::CAN_SFF_MASK | libc::CAN_EFF_FLAG | libc::CAN_RTR_FLAG;
            let filters: Vec<CanFilter> = ids.iter().map(|&id| CanFilter::new(id as u32, mask)).collect();
            if filters.is_empty() {
                socket.set_filter_drop_all().map_err(opt("CAN_RAW_FILTER"))?;
            } else {
                socket.set_filters(&filters).map_err(opt("CAN_RAW_FILTER"))?;
            }
        }
        socket
            .set_socket_option_int(libc::SOL_SOCKET, libc::SO_RCVBUF, RECEIVE_BUFFER_BYTES)
            .map_err(opt("SO_RCVBUF"))?;
        socket.set_socket_option_int(libc::SOL_SOCKET, libc::SO_RXQ_OVFL, 1).map_err(opt("SO_RXQ_OVFL"))?;
        // the controller's state changes as error frames (the filters pass
        // error frames by their mask, not by ID)
        socket.set_error_filter(ERROR_MASK).map_err(opt("CAN_RAW_ERR_FILTER"))?;
        match wait {
            Wait::NonBlocking => socket.set_nonblocking(true).map_err(opt("O_NONBLOCK"))?,
            Wait::Timeout(d) => socket.set_read_timeout(d).map_err(opt("SO_RCVTIMEO"))?,
        }
        Ok(SocketBus {
            socket,
            iface: iface.to_string(),
            ids,
            drops: 0,
            reported_drops: 0,
            held: None,
            inbox: std::collections::VecDeque::with_capacity(BATCH),
            outbox: None,
            calls: 0,
            controller: hev_ecu::ControllerState::ErrorActive,
            error_frames: 0,
        })
    }

    /// Error frames read so far.
    pub fn error_frames(&self) -> u64 {
        self.error_frames
    }

    /// The interface's name (for traces: `canplayer` needs no mapping).
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// The IDs the filters let through (empty: all).
    pub fn accepted_ids(&self) -> &[u16] {
        &self.ids
    }

    /// Frames the kernel dropped for this socket because its queue was full.
    pub fn kernel_drops(&self) -> u32 {
        self.drops
    }

    /// System calls made on the socket so far (reads and sends).
    pub fn socket_calls(&self) -> u64 {
        self.calls
    }

    /// Reads what is waiting, up to [`BATCH`] frames, with one `recvmmsg`
    /// into the inbox, each with the drop count the kernel attaches
    /// (`SO_RXQ_OVFL`). It waits as the socket is set up for the first frame
    /// only (`MSG_WAITFORONE`).
    fn read_batch(&mut self) -> std::io::Result<()> {
        const FRAME: usize = std::mem::size_of::<libc::can_frame>();
        // SAFETY: plain C structs, for which all zeroes is a valid value.
        let mut frames: [libc::can_frame; BATCH] = unsafe { std::mem::zeroed() };
        let mut iovs: [libc::iovec; BATCH] = unsafe { std::mem::zeroed() };
        let mut msgs: [libc::mmsghdr; BATCH] = unsafe { std::mem::zeroed() };
        // room for one u32 control message (and the timestamps some kernels add)
        let mut control = [[0u64; 16]; BATCH];
        for (((m, iov), frame), ctl) in msgs.iter_mut().zip(&mut iovs).zip(&mut frames).zip(&mut control) {
            iov.iov_base = (frame as *mut libc::can_frame).cast();
            iov.iov_len = FRAME;
            m.msg_hdr.msg_iov = iov;
            m.msg_hdr.msg_iovlen = 1;
            m.msg_hdr.msg_control = ctl.as_mut_ptr().cast();
            m.msg_hdr.msg_controllen = std::mem::size_of_val(ctl) as _;
        }
        self.calls += 1;
        // SAFETY: every header points at live buffers of the lengths given.
        let n = unsafe {
            libc::recvmmsg(
                self.socket.as_raw_fd(),
                msgs.as_mut_ptr(),
                BATCH as libc::c_uint,
                libc::MSG_WAITFORONE,
                std::ptr::null_mut(),
            )
        };
        if n < 0 {
            return Err(std::io::Error::last_os_error());
        }
        for (m, frame) in msgs.iter().zip(frames).take(n as usize) {
            if m.msg_len as usize != FRAME {
                return Err(std::io::Error::from(std::io::ErrorKind::InvalidData));
            }
            // SAFETY: the kernel filled msg_control with msg_controllen bytes of cmsgs.
            unsafe {
                let mut c = libc::CMSG_FIRSTHDR(&m.msg_hdr);
                while !c.is_null() {
                    if (*c).cmsg_level == libc::SOL_SOCKET && (*c).cmsg_type == libc::SO_RXQ_OVFL {
                        self.drops = std::ptr::read_unaligned(libc::CMSG_DATA(c).cast::<u32>());
                    }
                    c = libc::CMSG_NXTHDR(&m.msg_hdr, c);
                }
            }
            self.inbox.push_back((CanFrame::from(frame), self.drops));
        }
        Ok(())
    }

    /// Sends `frames` in order with one `sendmmsg` per [`BATCH`]; returns how
    /// many the kernel took (fewer if its queue filled: the rest were not
    /// sent).
    pub fn transmit_batch(&mut self, frames: &[CanFrame]) -> std::io::Result<usize> {
        use socketcan::frame::AsPtr;
        let mut sent = 0;
        for chunk in frames.chunks(BATCH) {
            // SAFETY: plain C structs, for which all zeroes is a valid value.
            let mut iovs: [libc::iovec; BATCH] = unsafe { std::mem::zeroed() };
            let mut msgs: [libc::mmsghdr; BATCH] = unsafe { std::mem::zeroed() };
            for ((m, iov), f) in msgs.iter_mut().zip(&mut iovs).zip(chunk) {
                iov.iov_base = f.as_ptr().cast_mut().cast();
                iov.iov_len = f.size();
                m.msg_hdr.msg_iov = iov;
                m.msg_hdr.msg_iovlen = 1;
            }
            self.calls += 1;
            // SAFETY: each header points at a frame of `chunk`, alive and
            // unchanged for the call (the kernel only reads it).
            let n =
                unsafe { libc::sendmmsg(self.socket.as_raw_fd(), msgs.as_mut_ptr(), chunk.len() as libc::c_uint, 0) };
            if n < 0 {
                let e = std::io::Error::last_os_error();
                return if matches!(e.raw_os_error(), Some(libc::EAGAIN | libc::ENOBUFS)) { Ok(sent) } else { Err(e) };
            }
            sent += n as usize;
            if (n as usize) < chunk.len() {
                break;
            }
        }
        Ok(sent)
    }

    /// From now on `transmit` keeps its frames for [`SocketBus::uncork`]
    /// (and reports them accepted).
    pub fn cork(&mut self) {
        self.outbox.get_or_insert_with(|| Vec::with_capacity(BATCH));
    }

    /// Sends what was kept since [`SocketBus::cork`], in order, in batches,
    /// retrying a full queue (100 × 100 µs), and stops keeping.
    pub fn uncork(&mut self) -> Flushed {
        let Some(out) = self.outbox.take() else { return Flushed::default() };
        let mut done = 0;
        for _ in 0..100 {
            match self.transmit_batch(&out[done..]) {
                Ok(n) => done += n,
                Err(_) => break,
            }
            if done == out.len() {
                break;
            }
            std::thread::sleep(Duration::from_micros(100));
        }
        Flushed { sent: done, failed: out.len() - done }
    }
}

impl hev_ecu::driver::CanController for SocketBus {
    /// As the error frames read so far tell it (a controller starts
    /// error-active).
    fn controller_state(&mut self) -> hev_ecu::ControllerState {
        self.controller
    }
}

impl Can for SocketBus {
    type Frame = CanFrame;
    type Error = BusError;

    fn transmit(&mut self, frame: &CanFrame) -> nb::Result<Option<CanFrame>, BusError> {
        if let Some(out) = self.outbox.as_mut() {
            out.push(*frame);
            return Ok(None);
        }
        self.calls += 1;
        self.socket.transmit(frame).map_err(|e| e.map(BusError::Socket))
    }

    /// The next frame the filters let through. A rise of the kernel's drop
    /// count is reported first, once, as an overrun (the frame read with it
    /// comes next); error frames are errors.
    fn receive(&mut self) -> nb::Result<CanFrame, BusError> {
        use socketcan::ShouldRetry;
        if let Some(f) = self.held.take() {
            return Ok(f);
        }
        // error frames taken in this call: bounded, so that a flood of them
        // cannot hold the caller (it asks again on its next pass)
        for _ in 0..4 * BATCH {
            if self.inbox.is_empty() {
                match self.read_batch() {
                    Ok(()) => {}
                    Err(e) if e.should_retry() => return Err(nb::Error::WouldBlock),
                    Err(e) => return Err(nb::Error::Other(BusError::Socket(e.into()))),
                }
            }
            let Some((f, drops)) = self.inbox.pop_front() else { return Err(nb::Error::WouldBlock) };
            if let CanFrame::Error(e) = f {
                // the controller's state: taken, and the next frame read
                self.error_frames += 1;
                let data = embedded_can::Frame::data(&e);
                self.controller = controller_state_after(self.controller, e.error_bits(), data);
                continue;
            }
            if drops != self.reported_drops {
                let lost = drops.wrapping_sub(self.reported_drops);
                self.reported_drops = drops;
                self.held = Some(f);
                return Err(nb::Error::Other(BusError::Overrun { lost }));
            }
            return Ok(f);
        }
        Err(nb::Error::WouldBlock)
    }
}

/// How often this process has blocked and been woken (voluntary context
/// switches, `getrusage`): what a lockstep tick costs in wake-ups.
pub fn wakeups() -> u64 {
    // SAFETY: getrusage writes one rusage into the struct given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return 0;
    }
    u.ru_nvcsw as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_frames_move_the_controller_state_as_linux_can_error_h_says() {
        use hev_ecu::ControllerState::*;
        let z = [0u8; 8];
        let crtl = |b: u8| [0, b, 0, 0, 0, 0, 0, 0];
        // CAN_ERR_BUSOFF; CAN_ERR_RESTARTED
        assert_eq!(controller_state_after(ErrorActive, 0x040, &z), BusOff);
        assert_eq!(controller_state_after(BusOff, 0x100, &z), ErrorActive);
        // CAN_ERR_CRTL with CAN_ERR_CRTL_TX_PASSIVE, _RX_PASSIVE, _ACTIVE
        assert_eq!(controller_state_after(ErrorActive, 0x004, &crtl(0x20)), ErrorPassive);
        assert_eq!(controller_state_after(ErrorActive, 0x004, &crtl(0x10)), ErrorPassive);
        assert_eq!(controller_state_after(ErrorPassive, 0x004, &crtl(0x40)), ErrorActive);
        // a warning (CAN_ERR_CRTL_TX_WARNING 0x08) or a bus error
        // (CAN_ERR_BUSERROR 0x080) leaves it; a passive report cannot end
        // a bus-off; data[1] is read only with CAN_ERR_CRTL
        assert_eq!(controller_state_after(ErrorActive, 0x004, &crtl(0x08)), ErrorActive);
        assert_eq!(controller_state_after(ErrorPassive, 0x080, &z), ErrorPassive);
        assert_eq!(controller_state_after(BusOff, 0x004, &crtl(0x20)), BusOff);
        assert_eq!(controller_state_after(ErrorActive, 0x080, &crtl(0x20)), ErrorActive);
        // a cut-short error frame
        assert_eq!(controller_state_after(ErrorActive, 0x004, &[]), ErrorActive);
        // bus-off wins over a restart in the same frame
        assert_eq!(controller_state_after(ErrorActive, 0x140, &z), BusOff);
    }

    #[test]
    fn the_ecu_and_the_plant_filter_for_what_the_dbc_says_they_read() {
        let ecu: Vec<&str> = hev_protocol::received_by("ECU").map(|m| m.name).collect();
        assert!(
            ecu.contains(&"DRIVER_Command") && ecu.contains(&"PLANT_Engine") && ecu.contains(&"PLANT_Sync"),
            "{ecu:?}"
        );
        assert!(!ecu.iter().any(|n| n.starts_with("ECU_")), "the ECU does not read its own frames: {ecu:?}");
        let plant: Vec<&str> = hev_protocol::received_by("PLANT").map(|m| m.name).collect();
        assert!(plant.contains(&"ECU_ActuatorCommand") && plant.contains(&"ECU_SyncAck"), "{plant:?}");
        assert!(!plant.iter().any(|n| n.starts_with("PLANT_")), "{plant:?}");
    }

    #[test]
    fn a_missing_interface_says_how_to_make_one() {
        let Err(e) = SocketBus::open("nosuch0", Accept::All, Wait::NonBlocking) else {
            panic!("nosuch0 opened");
        };
        let msg = e.to_string();
        assert!(msg.contains("nosuch0") && msg.contains("ip link add dev nosuch0 type vcan"), "{msg}");
    }
}
