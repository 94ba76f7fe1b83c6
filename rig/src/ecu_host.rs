//! The ECU firmware on Linux: the same core and driver as on a chip, over
//! socketcan's `CanSocket` (an `embedded_can::nb::Can`), the wall clock,
//! files for the calibration and fault memory, and a lamp that logs.
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hev_ecu::driver::{Clock, EcuDriver};
use hev_ecu::storage::{Block, Storage, StorageError};
use hev_ecu::{Ecu, Mode};
use socketcan::{CanSocket, Socket};

use crate::percentiles;

/// Microseconds since the runner started.
pub struct WallClock(Instant);

impl Clock for WallClock {
    fn now_us(&mut self) -> u64 {
        self.0.elapsed().as_micros() as u64
    }
}

/// The malfunction indicator lamp on a host: a line on stderr when it changes.
#[derive(Default)]
pub struct LoggedLamp {
    on: Option<bool>,
}

impl embedded_hal::digital::ErrorType for LoggedLamp {
    type Error = core::convert::Infallible;
}

impl embedded_hal::digital::OutputPin for LoggedLamp {
    fn set_low(&mut self) -> Result<(), Self::Error> {
        if self.on != Some(false) {
            if self.on.is_some() {
                eprintln!("hev ecu: MIL off");
            }
            self.on = Some(false);
        }
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Self::Error> {
        if self.on != Some(true) {
            eprintln!("hev ecu: MIL on");
            self.on = Some(true);
        }
        Ok(())
    }
}

/// Records in a folder: `calibration.bin`, `faults.bin`.
pub struct FileStorage(pub PathBuf);

impl FileStorage {
    fn path(&self, b: Block) -> PathBuf {
        self.0.join(match b {
            Block::Calibration => "calibration.bin",
            Block::FaultMemory => "faults.bin",
        })
    }
}

impl Storage for FileStorage {
    fn read(&mut self, b: Block, buf: &mut [u8]) -> Result<usize, StorageError> {
        match std::fs::read(self.path(b)) {
            Ok(d) if d.len() <= buf.len() => {
                buf[..d.len()].copy_from_slice(&d);
                Ok(d.len())
            }
            Ok(_) => Err(StorageError::TooLarge),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Err(StorageError::Empty),
            Err(_) => Err(StorageError::Device),
        }
    }
    fn write(&mut self, b: Block, data: &[u8]) -> Result<(), StorageError> {
        let p = self.path(b);
        let tmp = p.with_extension("tmp");
        std::fs::write(&tmp, data).and_then(|_| std::fs::rename(&tmp, &p)).map_err(|_| StorageError::Device)
    }
}

/// What a run of the host ECU did.
#[derive(Debug)]
pub struct EcuRunReport {
    /// Control steps run.
    pub steps: u64,
    /// Frames received and sent.
    pub received: u64,
    /// Frames sent.
    pub sent: u64,
    /// Frames the socket refused.
    pub send_failed: u64,
    /// Lateness of each step behind its deadline, microseconds: p50, p99, max.
    pub lateness_us: (u64, u64, u64),
    /// Final mode.
    pub mode: Mode,
    /// DTCs stored.
    pub dtcs: usize,
}

/// Simulated time for lockstep: the time of the last sync tick.
#[derive(Clone, Default)]
pub struct SimClock(pub std::rc::Rc<std::cell::Cell<u64>>);

impl Clock for SimClock {
    fn now_us(&mut self) -> u64 {
        self.0.get()
    }
}

fn open(iface: &str, lockstep: bool) -> Result<CanSocket, String> {
    let socket = CanSocket::open(iface).map_err(|e| format!("cannot open CAN interface {iface}: {e}"))?;
    if lockstep {
        // Block up to 1 ms for a frame: no busy loop, and the sync frame is
        // answered as soon as it arrives.
        socket.set_read_timeout(Duration::from_millis(1)).map_err(|e| format!("{iface}: {e}"))?;
    } else {
        socket.set_nonblocking(true).map_err(|e| format!("{iface}: cannot set non-blocking: {e}"))?;
    }
    Ok(socket)
}

/// Runs the ECU on a SocketCAN interface for `duration` of wall time
/// (forever if None). Real time: the 10 ms task on absolute deadlines.
/// Lockstep: one step per PLANT_Sync, at the tick's simulated time.
pub fn run(
    iface: &str,
    storage_dir: &Path,
    duration: Option<Duration>,
    lockstep: bool,
) -> Result<EcuRunReport, String> {
    let socket = open(iface, lockstep)?;
    std::fs::create_dir_all(storage_dir).map_err(|e| format!("{}: {e}", storage_dir.display()))?;
    let mut storage = FileStorage(storage_dir.to_path_buf());
    let ecu = Ecu::from_storage(&mut storage, 0);
    let start = Instant::now();
    let over = |start: Instant| duration.is_some_and(|d| start.elapsed() >= d);
    let (mut steps, mut received, mut sent, mut send_failed) = (0u64, 0u64, 0u64, 0u64);
    let mut lateness = Vec::new();
    let ecu = if lockstep {
        let sim = SimClock::default();
        let mut driver = EcuDriver::new(ecu, socket, sim.clone(), LoggedLamp::default());
        while !over(start) {
            if driver.receive_one() {
                received += 1;
            }
            if let Some(tick) = driver.ecu.sync_pending() {
                let now_ms = tick.wrapping_mul(10);
                sim.0.set(now_ms as u64 * 1000);
                let p = driver.step_now(now_ms);
                steps += 1;
                sent += p.sent as u64;
                send_failed += p.send_failed as u64;
                if let Err(e) = driver.persist(&mut storage) {
                    eprintln!("hev ecu: cannot store the fault memory: {e:?}");
                }
            }
        }
        driver.into_parts().0
    } else {
        let mut driver = EcuDriver::new(ecu, socket, WallClock(start), LoggedLamp::default());
        // The core keeps an absolute schedule (poll_at): a late wake-up
        // delays one step, never the ones after it.
        while !over(start) {
            let due = start + Duration::from_micros(driver.deadline_us());
            let now = Instant::now();
            let p = driver.poll();
            received += p.received as u64;
            if p.stepped {
                steps += 1;
                sent += p.sent as u64;
                send_failed += p.send_failed as u64;
                lateness.push(now.saturating_duration_since(due).as_micros() as u64);
                if let Err(e) = driver.persist(&mut storage) {
                    eprintln!("hev ecu: cannot store the fault memory: {e:?}");
                }
            }
            // Wake for the next frame or deadline, whichever is first
            // (frames are drained every 500 µs).
            let next = start + Duration::from_micros(driver.deadline_us());
            std::thread::sleep(next.saturating_duration_since(Instant::now()).min(Duration::from_micros(500)));
        }
        driver.into_parts().0
    };
    Ok(EcuRunReport {
        steps,
        received,
        sent,
        send_failed,
        lateness_us: percentiles(lateness),
        mode: ecu.mode(),
        dtcs: ecu.faults().records.len(),
    })
}
