//! The rig's nodes as Linux processes: the same nodes as in process
//! (`hev_sim`), on a SocketCAN interface.
//! - [`socket`]: the adapter, with acceptance filters and kernel drop counts;
//! - [`pacing`]: real time on absolute deadlines;
//! - [`ecu_host`]: `hev ecu`, the firmware's core and driver on the socket;
//! - [`plant_host`]: `hev plant`, the plant (and the scenario's DRIVER) in
//!   real time or in lockstep with the ECU;
//! - [`storage`]: the ECU's records in files;
//! - [`a2l`]: the ECU's A2L for XCP (`hev a2l`);
//! - [`slcan_bus`]: an SLCAN stream (an emulated chip's UART) as a bus, and
//!   [`fil`]: `hev fil`, the firmware image on QEMU in lockstep with the plant.
#![deny(unsafe_code)]

pub mod a2l;
pub mod ecu_host;
pub mod fil;
pub mod pacing;
pub mod plant_host;
pub mod slcan_bus;
pub mod socket;
pub mod storage;

/// What a host run refuses.
#[derive(Debug, thiserror::Error)]
pub enum HostError {
    /// The interface.
    #[error(transparent)]
    Socket(#[from] socket::SocketError),
    /// A simulation error (plant step, trace).
    #[error(transparent)]
    Sim(#[from] hev_sim::SimError),
    /// The storage folder.
    #[error("{path}: {source}")]
    Storage {
        /// The folder.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The bus takes no frames (a full transmit queue that never drains).
    #[error("{iface}: the bus takes no frames")]
    BusStuck {
        /// The interface.
        iface: String,
    },
    /// Bad options.
    #[error("{0}")]
    Usage(String),
    /// The link to the other node closed mid-run.
    #[error("{iface}: the link closed at {t_ms} ms of simulated time ({why}); the run stopped there")]
    LinkLost {
        /// The link.
        iface: String,
        /// Simulated time when it was seen.
        t_ms: u64,
        /// Why.
        why: String,
    },
    /// The SLCAN link (hev fil).
    #[error(transparent)]
    Slcan(#[from] slcan_bus::SlcanBusError),
    /// The emulated chip (hev fil).
    #[error(transparent)]
    Fil(#[from] fil::FilError),
}

static STOP: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

extern "C" fn on_stop_signal(_: libc::c_int) {
    STOP.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// From now on SIGINT and SIGTERM end `hev ecu` and `hev plant` cleanly:
/// the loop stops at its next pass and the run's report (frames, drops,
/// lateness) is printed, as on a bench stopped with Ctrl-C.
#[allow(unsafe_code)]
pub fn stop_on_signals() {
    let handler = on_stop_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
    }
}

/// Whether a stop signal arrived.
pub fn stop_requested() -> bool {
    STOP.load(std::sync::atomic::Ordering::Relaxed)
}
