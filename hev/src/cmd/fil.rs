//! `hev fil`: the firmware image in the loop (hev_host::fil).
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Duration;

use hev_host::plant_host::{PlantHostOptions, Timing};
use hev_plant::VehicleParams;
use hev_sim::scenario::Scenario;

use crate::args::{ClockArgs, VehicleArgs};
use crate::cmd::plant::{PlantFiles, print_plant_run};
use crate::error::CliError;

/// Firmware in the loop: the ECU's own Cortex-M4 image on QEMU against the plant.
///
/// The image runs on QEMU's emulated Arm MPS2 AN386, its CAN an SLCAN link
/// on UART0, against the plant for a scenario: the command starts the
/// emulator, runs, stops it. In lockstep (the default) the trace is the one
/// `hev plant --lockstep` writes against `hev ecu --lockstep` on vcan0,
/// byte for byte; with --realtime the plant keeps the wall clock and the
/// image its SysTick, and a link lost mid-run leaves the plant running into
/// its safe defaults (reported). Exits 1 naming the part that failed
/// (emulator, image, link, unanswered ticks). The image's records live in
/// its own kept RAM: nothing is written on the host but --log and --csv.
#[derive(clap::Args)]
pub struct Args {
    /// Built-in scenario or a scenario file.
    scenario: String,
    /// The firmware image (ELF).
    #[arg(long, default_value = "firmware/target/thumbv7em-none-eabihf/release/hev-ecu-firmware")]
    image: PathBuf,
    /// The emulator.
    #[arg(long, default_value = "qemu-system-arm")]
    qemu: String,
    /// candump-format trace of every frame sent and received.
    #[arg(long)]
    log: Option<PathBuf>,
    /// CSV of the run (every 10 ms).
    #[arg(long)]
    csv: Option<PathBuf>,
    /// The interface named on the trace's lines (where a replay goes).
    #[arg(long, default_value = "vcan0")]
    channel: String,
    /// Counts instructions: the emulator's clock advances 1 ns per instruction (QEMU -icount shift=0), and the image's cycles per step become instructions per step (slower).
    #[arg(long, conflicts_with = "realtime")]
    icount: bool,
    /// Real time: the plant on the wall clock, the image on its own SysTick (its step lateness and deadline misses in its status lines), instead of lockstep.
    #[arg(long)]
    realtime: bool,
    /// Real time: a bus fault on the image's link from FROM to TO seconds of wall clock after the start (e.g. 3..3.5): its transmissions fail, it goes bus-off (ISO 11898-1 fault confinement), sets U0001-88 and, once the fault has ended, recovers; each silence of the ECU is reported with the plant's safe defaults.
    #[arg(long, requires = "realtime", value_name = "FROM..TO", value_parser = parse_window)]
    bus_fault: Option<(Duration, Duration)>,
    /// Secures the run with SecOC (#31) under this key file (`hev keys new`): the image gets the keys over UDS before the run (RoutineControl 0x0202, as an end-of-line tool provisions a part), the plant and the driver node take them directly. Each emulator start is a new part (its kept RAM does not outlive the emulator), so its trip counter starts at 1 again: runs under the same keys share freshness values.
    #[arg(long, value_name = "FILE")]
    keys: Option<PathBuf>,
    #[command(flatten)]
    clock: ClockArgs,
    #[command(flatten)]
    vehicle: VehicleArgs,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    let params = a.vehicle.load()?;
    hev_host::stop_on_signals();
    let timing = if a.realtime { Timing::RealTime } else { Timing::Lockstep };
    let files = PlantFiles { log: a.log, csv: a.csv, t0_us: a.clock.t0_us() };
    fil(&a.scenario, &a.image, (&a.qemu, a.icount, timing, a.bus_fault), &a.channel, files, &params, a.keys.as_deref())
}

/// `FROM..TO` in seconds, FROM before TO.
fn parse_window(s: &str) -> Result<(Duration, Duration), String> {
    let (from, to) = s.split_once("..").ok_or_else(|| format!("`{s}` is not FROM..TO (seconds, e.g. 3..3.5)"))?;
    let secs = |v: &str| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite() && *x >= 0.0 && *x < 1e6)
            .map(Duration::from_secs_f64)
            .ok_or_else(|| format!("`{v}` in `{s}` is not a number of seconds from 0"))
    };
    let (from, to) = (secs(from)?, secs(to)?);
    if to <= from {
        return Err(format!("`{s}` ends before it starts"));
    }
    Ok((from, to))
}

/// The firmware image in the loop (hev_host::fil).
fn fil(
    scenario: &str,
    image: &Path,
    (qemu, icount, timing, bus_fault): (&str, bool, Timing, Option<(Duration, Duration)>),
    channel: &str,
    files: PlantFiles,
    params: &VehicleParams,
    keys: Option<&Path>,
) -> Result<(), CliError> {
    let sc = Scenario::load(scenario)?;
    let keys = keys.map(hev_sim::keys::load).transpose()?;
    let mut trace = files.open_trace()?;
    let mut csv = files.open_csv()?;
    let plant = PlantHostOptions {
        iface: "the firmware image",
        channel,
        scenario: &sc,
        drive: true,
        timing,
        params,
        log: trace.as_mut().map(|w| w as &mut dyn Write),
        csv: csv.as_mut().map(|w| w as &mut dyn Write),
        t0_us: files.t0_us,
        // the emulated chip answers more slowly than a process
        ack_timeout: Duration::from_millis(1000),
        keys: keys.as_ref(),
    };
    let r = hev_host::fil::run(hev_host::fil::FilOptions { image, qemu, icount, plant, bus_fault })?;
    files.flush_trace(trace)?;
    let lockstep = timing == Timing::Lockstep;
    print_plant_run(&sc, &r.plant, files.csv.as_deref(), "the image's SLCAN link", lockstep, params)?;
    println!("SLCAN lines refused on the link: {}", r.refused);
    if let Some(trip) = r.secoc_trip {
        println!("SecOC: the image provisioned over UDS (RoutineControl 0x0202), trip counter {trip}");
    }
    for line in &r.image_output {
        println!("image: {line}");
    }
    let ms = |t: Option<u64>| t.map_or_else(|| "never".to_string(), |t| format!("{t} ms"));
    for s in &r.plant.silences {
        let after = s.last_command_ms.map_or(String::new(), |c| format!(", {} ms after it", s.safe_defaults_ms - c));
        println!(
            "the ECU fell silent: its last command at {}; the plant's safe defaults from {} ms{after}; its commands back at {}",
            ms(s.last_command_ms),
            s.safe_defaults_ms,
            ms(s.back_ms)
        );
    }
    if let Some(loss) = &r.plant.link_lost {
        let after = match (loss.last_command_ms, loss.safe_defaults_ms) {
            (Some(c), Some(s)) => format!(", {} ms after the ECU's last command", s.saturating_sub(c)),
            _ => String::new(),
        };
        println!(
            "link lost at {} ms ({}); the ECU's last command at {}; the plant's safe defaults from {}{after}",
            loss.at_ms,
            loss.why,
            ms(loss.last_command_ms),
            ms(loss.safe_defaults_ms)
        );
        let end = r.emulator_end.clone().unwrap_or_else(|| "the emulator was still running".to_string());
        return Err(hev_host::HostError::from(hev_host::fil::FilError::LostMidRun { at_ms: loss.at_ms, end }).into());
    }
    if icount {
        // the last status line's "step cycles mean M max X", 40 instructions a cycle
        let cycles = r.image_output.iter().rev().find_map(|l| {
            let rest = l.split_once("step cycles mean ")?.1;
            let (mean, max) = rest.split_once(" max ")?;
            Some((mean.trim().parse::<u64>().ok()?, max.trim().parse::<u64>().ok()?))
        });
        match cycles {
            Some((mean, max)) => println!(
                "instructions per 10 ms step (the step and the sending of its frames), on the target (-icount shift=0, 40 per cycle): mean {}, max {}",
                mean * 40,
                max * 40
            ),
            None => {
                println!("instructions per step: the image printed no status line (it prints one every 1000 steps)")
            }
        }
    }
    Ok(())
}
