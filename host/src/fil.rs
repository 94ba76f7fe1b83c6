//! Firmware in the loop (`hev fil`): the ECU's own Cortex-M4 image on
//! QEMU's emulated Arm MPS2 AN386, its CAN an SLCAN link on the emulated
//! UART0, and the plant process on the other end of that link.
//!
//! The plant drives the image directly through [`SlcanBus`] (what `slcand`
//! would do for a kernel bus), either
//! - in lockstep: each PLANT_Sync waits for the image's ECU_SyncAck, so the
//!   run is deterministic and its trace is, byte for byte, the one the host
//!   ECU gives on vcan0 and the in-process bus with `--handshake`; or
//! - in real time: the plant on the wall clock, the image on its own
//!   SysTick; the image reports its step lateness and deadline misses, and
//!   a link lost mid-run (the emulator or the link gone) leaves the plant
//!   running alone into its safe defaults.
//!
//! One call starts the emulator, opens the link, runs the scenario and
//! stops the emulator, whatever happened.
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::HostError;
use crate::plant_host::{self, PlantHostOptions, PlantRun};
use crate::slcan_bus::SlcanBus;
use hev_sim::uds_client::{CanTransport, Client};

/// Why the firmware-in-the-loop run could not start or finish.
#[derive(Debug, thiserror::Error)]
pub enum FilError {
    /// No emulator.
    #[error("{qemu} cannot be started ({source}): install it, e.g. `apt-get install qemu-system-arm` (ci/setup does)")]
    QemuMissing {
        /// The program tried.
        qemu: String,
        /// Why.
        source: std::io::Error,
    },
    /// No image.
    #[error("no firmware image at {}: build it with `cd firmware && cargo build --release` (target thumbv7em-none-eabihf)", path.display())]
    ImageMissing {
        /// Where it was looked for.
        path: PathBuf,
    },
    /// The emulator ended before its UART listened.
    #[error("the emulator exited ({status}); it printed:\n{output}")]
    QemuExited {
        /// Its exit status.
        status: String,
        /// What it printed.
        output: String,
    },
    /// The UART never listened.
    #[error("the emulated UART on 127.0.0.1:{port} did not listen within {seconds} s; the emulator printed:\n{output}")]
    UartSilent {
        /// The TCP port.
        port: u16,
        /// The wait.
        seconds: u64,
        /// What it printed.
        output: String,
    },
    /// Real time: the link to the image was lost mid-run (the plant ran on
    /// into its safe defaults; the run's report was printed).
    #[error("the image's link was lost mid-run at {at_ms} ms: {end}")]
    LostMidRun {
        /// Simulated time the loss was seen, ms.
        at_ms: u64,
        /// The emulator's end, if it ended.
        end: String,
    },
    /// The image refused its SecOC keys, or did not answer.
    #[error("the image was not provisioned with its SecOC keys over UDS: {why}; it printed:\n{output}")]
    Provisioning {
        /// The tester's error.
        why: String,
        /// What it printed.
        output: String,
    },
    /// The image did not answer every tick.
    #[error("the image left {ticks} lockstep tick(s) unanswered; it printed:\n{output}")]
    Unanswered {
        /// How many.
        ticks: u64,
        /// What it printed.
        output: String,
    },
}

/// Options of a firmware-in-the-loop run.
pub struct FilOptions<'a> {
    /// The ELF image.
    pub image: &'a Path,
    /// The emulator (`qemu-system-arm`).
    pub qemu: &'a str,
    /// Runs the emulator with `-icount shift=0`: its clock advances 1 ns
    /// per instruction, so the image's cycle counts are instruction counts
    /// (40 per 25 MHz cycle). Slower.
    pub icount: bool,
    /// The plant's run: its scenario, vehicle, trace, channel name, timing
    /// (lockstep or real time). Its `iface` names the link in errors.
    pub plant: PlantHostOptions<'a>,
    /// A bus fault on the image's link from the run's start, wall clock:
    /// its transmissions fail over the window, it goes bus-off and
    /// recovers after ([`SlcanBus::inject_bus_fault`]).
    pub bus_fault: Option<(Duration, Duration)>,
}

/// What a firmware-in-the-loop run did.
pub struct FilRun {
    /// The plant's side: samples, frames, round trips.
    pub plant: PlantRun,
    /// What the image printed over semihosting (its status lines: steps,
    /// lateness, deadline misses, SLCAN discards, stack high-water mark).
    pub image_output: Vec<String>,
    /// Lines refused on the link (the image's BEL answers, and lines from
    /// it this end could not parse).
    pub refused: u32,
    /// Real time, link lost: how the emulator ended, if it had.
    pub emulator_end: Option<String>,
    /// The trip the image's freshness master moved to when its SecOC keys
    /// were provisioned (None: not secured).
    pub secoc_trip: Option<u16>,
}

/// The emulator, stopped when dropped.
struct Emulator {
    child: Child,
    output: Arc<Mutex<Vec<String>>>,
}

impl Emulator {
    fn output(&self) -> String {
        self.output.lock().map(|o| o.join("\n")).unwrap_or_default()
    }

    fn lines(&self) -> Vec<String> {
        self.output.lock().map(|o| o.clone()).unwrap_or_default()
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A TCP port nobody listens on now.
fn free_port() -> std::io::Result<u16> {
    Ok(std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port())
}

fn start(o: &FilOptions<'_>, port: u16) -> Result<Emulator, HostError> {
    if !o.image.is_file() {
        return Err(FilError::ImageMissing { path: o.image.to_path_buf() }.into());
    }
    // in lockstep its semihosting command line asks for lockstep from boot
    let semihosting = match o.plant.timing {
        plant_host::Timing::Lockstep => "enable=on,target=native,arg=hev-ecu-firmware,arg=lockstep",
        plant_host::Timing::RealTime => "enable=on,target=native,arg=hev-ecu-firmware",
    };
    let mut child = Command::new(o.qemu)
        .args(["-M", "mps2-an386", "-nographic", "-monitor", "none"])
        .args(if o.icount { &["-icount", "shift=0,align=off,sleep=off"][..] } else { &[][..] })
        .args(["-semihosting-config", semihosting, "-kernel"])
        .arg(o.image)
        .args(["-serial", &format!("tcp:127.0.0.1:{port},server=on,wait=on,nodelay=on")])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|source| FilError::QemuMissing { qemu: o.qemu.to_string(), source })?;
    let output = Arc::new(Mutex::new(Vec::new()));
    let pipes: [Option<Box<dyn std::io::Read + Send>>; 2] = [
        child.stdout.take().map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
        child.stderr.take().map(|p| Box::new(p) as Box<dyn std::io::Read + Send>),
    ];
    for pipe in pipes.into_iter().flatten() {
        let out = Arc::clone(&output);
        std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                if let Ok(mut o) = out.lock() {
                    o.push(line);
                }
            }
        });
    }
    Ok(Emulator { child, output })
}

/// If the emulator has ended or ends within a second: why, as an error.
fn exited(emu: &mut Emulator) -> Option<FilError> {
    let end = Instant::now() + Duration::from_secs(1);
    loop {
        if let Ok(Some(status)) = emu.child.try_wait() {
            // let the readers take the last of its output
            std::thread::sleep(Duration::from_millis(50));
            return Some(FilError::QemuExited { status: status.to_string(), output: emu.output() });
        }
        if Instant::now() > end {
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Connects to the emulated UART once it listens (QEMU holds the chip
/// until a client connects).
fn connect(emu: &mut Emulator, port: u16) -> Result<TcpStream, HostError> {
    const WAIT_S: u64 = 30;
    let end = Instant::now() + Duration::from_secs(WAIT_S);
    loop {
        if let Ok(s) = TcpStream::connect(("127.0.0.1", port)) {
            return Ok(s);
        }
        if let Ok(Some(status)) = emu.child.try_wait() {
            return Err(FilError::QemuExited { status: status.to_string(), output: emu.output() }.into());
        }
        if Instant::now() > end {
            return Err(FilError::UartSilent { port, seconds: WAIT_S, output: emu.output() }.into());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Runs the scenario with the firmware image in the loop.
pub fn run(o: FilOptions<'_>) -> Result<FilRun, HostError> {
    let port = free_port().map_err(|e| HostError::Usage(format!("no free TCP port on 127.0.0.1: {e}")))?;
    let mut emu = start(&o, port)?;
    let stream = connect(&mut emu, port)?;
    let link = format!("{} (mps2-an386 UART0 on tcp:127.0.0.1:{port})", o.plant.iface);
    let wait = match o.plant.timing {
        plant_host::Timing::Lockstep => Some(Duration::from_millis(1)),
        plant_host::Timing::RealTime => None,
    };
    let mut bus = match SlcanBus::open(stream, &link, wait) {
        Ok(bus) => bus,
        // the link broke because the emulator ended (e.g. an image it
        // could not load): say that, with what it printed
        Err(e) => return Err(exited(&mut emu).map_or(e.into(), HostError::from)),
    };
    // what the ECU reads, as a gateway's filter would pass it
    let ecu_reads: Vec<u16> = hev_protocol::received_by("ECU").map(|m| m.id).collect();
    bus.forward_only(&ecu_reads);
    // SecOC (#31): the image's keys over UDS, as an end-of-line tool
    // provisions a part, before the run (its frames are not in the trace);
    // the image then stores its trip before it sends under it
    let mut secoc_trip = None;
    if let Some(keys) = o.plant.keys {
        let mut tester = Client::new(CanTransport::new(bus, hev_ecu::isotp::Config::default()));
        let trip = tester
            .provision_secoc(keys)
            .map_err(|e| FilError::Provisioning { why: e.to_string(), output: emu.output() })?;
        secoc_trip = Some(trip);
        bus = tester.transport.into_inner();
    }
    if let Some((from, to)) = o.bus_fault {
        bus.inject_bus_fault(from, to);
    }
    let r = match plant_host::run_on(o.plant, bus) {
        Ok(r) => r,
        // the link closed: the emulator's end, if it ended, says why
        Err(e @ (HostError::LinkLost { .. } | HostError::BusStuck { .. })) => {
            return Err(exited(&mut emu).map_or(e, HostError::from));
        }
        Err(e) => return Err(e),
    };
    if r.ack_timeouts > 0 {
        return Err(FilError::Unanswered { ticks: r.ack_timeouts, output: emu.output() }.into());
    }
    // The image prints its status every 1000 steps, right after the step
    // whose answer ended the run: wait (2 s at most) for that line, if the
    // run ends on one, before stopping the emulator.
    if r.ticks > 0 && r.ticks.is_multiple_of(1000) {
        let want = format!(": {} steps", r.ticks);
        let end = Instant::now() + Duration::from_secs(2);
        while Instant::now() < end && !emu.lines().iter().any(|l| l.contains(&want)) {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    // a real-time run that lost its link: the emulator's end, if it ended
    let emulator_end = match &r.link_lost {
        Some(_) => exited(&mut emu).map(|e| e.to_string()),
        None => None,
    };
    let image_output = emu.lines();
    drop(emu);
    Ok(FilRun { refused: r.link_errors, plant: r, image_output, emulator_end, secoc_trip })
}
