//! `hev`: the HEV rig's one command. It turns arguments into library calls:
//! runs in process (`hev_sim`), the ECU and plant on SocketCAN
//! (`hev_host`), the report (`hev_report`), the console (`hev_console`),
//! and decode/encode of candump lines. Exit codes: 0 done, 1 failed, 2 bad
//! usage or input (a file, key or value it names).
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use hev_host::plant_host::{PlantHostOptions, Timing};
use hev_plant::VehicleParams;
use hev_plant::runs::{summarise, write_csv};
use hev_protocol::busload;
use hev_sim::closed_loop;
use hev_sim::open_loop::PaperRun;
use hev_sim::scenario::{BUILT_IN, Scenario};

mod lines;

/// `hev --version`: the crate version, the git commit it was built from and
/// the first 8 bytes of the DBC's SHA-256.
const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("HEV_GIT_COMMIT"),
    ", dbc/hev.dbc sha256 ",
    env!("HEV_DBC_SHA256"),
    ")"
);

#[derive(Parser)]
#[command(name = "hev", version = VERSION, about = "HEV hardware-in-the-loop rig: ECU firmware + plant model over CAN")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// The vehicle and its overrides, shared by every command that simulates.
#[derive(clap::Args)]
struct VehicleArgs {
    /// Vehicle file (default: the paper's).
    #[arg(long)]
    vehicle: Option<PathBuf>,
    /// Parameter overrides, section.key=value (repeatable).
    #[arg(long = "set")]
    sets: Vec<String>,
    /// The PSD's ring-to-sun ratio ξ (the same as --set psd.ring_to_sun_ratio=X).
    #[arg(long)]
    ring_sun_ratio: Option<f64>,
}

/// The clock of a trace's timestamps.
#[derive(clap::Args)]
struct ClockArgs {
    /// Time of the run's start in the trace, seconds since the Unix epoch
    /// (default: now), so ASC and BLF conversions carry a real date; give a
    /// fixed value for traces that must compare byte for byte.
    #[arg(long)]
    t0: Option<f64>,
}

impl ClockArgs {
    fn t0_us(&self) -> Result<u64, CliError> {
        match self.t0 {
            None => Ok(closed_loop::epoch_now_us()),
            Some(t) if t.is_finite() && (0.0..1e11).contains(&t) => Ok((t * 1e6).round() as u64),
            Some(t) => Err(CliError::Usage(format!("--t0 must be seconds since the epoch in [0, 1e11), is {t}"))),
        }
    }
}

impl VehicleArgs {
    fn load(&self) -> Result<VehicleParams, CliError> {
        let mut sets = self.sets.clone();
        if let Some(xi) = self.ring_sun_ratio {
            sets.push(format!("psd.ring_to_sun_ratio={xi:?}"));
        }
        Ok(hev_plant::load::load_vehicle(self.vehicle.as_deref(), &sets)?)
    }
}

#[derive(Subcommand)]
enum Cmd {
    /// Runs scenarios closed loop (ECU + plant) on the in-process bus, or
    /// with --open-loop the paper's runs with Table 1's settings applied directly.
    Run {
        /// Built-in scenario (engine-drive, recharge, synergy), a scenario file, or "all".
        #[arg(default_value = "all")]
        scenario: String,
        /// Folder for the CSVs and traces.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Writes a candump-format trace of every frame per run.
        #[arg(long)]
        log: bool,
        /// Paces each 10 ms tick on the wall clock (absolute deadlines) and reports the jitter.
        #[arg(long)]
        realtime: bool,
        /// With --log: the in-process bus also carries the lockstep handshake (PLANT_Sync, ECU_SyncAck), so that the trace is, byte for byte, the one `hev plant --lockstep` writes against `hev ecu --lockstep` on vcan0.
        #[arg(long, requires = "log")]
        handshake: bool,
        /// No ECU and no bus: Table 1's settings straight on the plant (paper runs only).
        #[arg(long)]
        open_loop: bool,
        /// Open loop: run length (default: the paper's, 40 s or 20 s).
        #[arg(long)]
        duration_s: Option<f64>,
        /// The interface named on the trace's lines (where a replay goes).
        #[arg(long, default_value = "vcan0")]
        channel: String,
        #[command(flatten)]
        clock: ClockArgs,
        #[command(flatten)]
        vehicle: VehicleArgs,
    },
    /// Decodes candump log lines (stdin or a file) with the DBC.
    Decode {
        /// A candump log file; stdin if absent.
        file: Option<PathBuf>,
        /// One JSON object a line.
        #[arg(long)]
        json: bool,
    },
    /// Encodes JSON lines `{"name": MESSAGE, "signals": {SIGNAL: value or choice name}}`
    /// (stdin) into candump lines, with the DBC's range checks; signals left
    /// out are 0. E2E fields are written as given, unless --e2e.
    Encode {
        /// Fill each frame's alive counter and CRC (AUTOSAR E2E Profile 11,
        /// the message's E2EDataId), one counter sequence per message.
        #[arg(long)]
        e2e: bool,
    },
    /// Runs the ECU firmware on a SocketCAN interface (e.g. vcan0), real time.
    Ecu {
        /// The interface.
        #[arg(long)]
        can: String,
        /// Stops after this long (default: runs until killed).
        #[arg(long)]
        duration_s: Option<f64>,
        /// Folder for the calibration and fault memory records (default:
        /// $XDG_STATE_HOME/hev/ecu, or ~/.local/state/hev/ecu; printed at start).
        #[arg(long)]
        storage: Option<PathBuf>,
        /// Step on each PLANT_Sync at its simulated time instead of the wall clock.
        #[arg(long)]
        lockstep: bool,
        /// Run under SCHED_FIFO at this priority (1-99), ahead of ordinary processes.
        #[arg(long)]
        rt_priority: Option<i32>,
    },
    /// Runs the plant on a SocketCAN interface (e.g. vcan0) for a scenario,
    /// playing its DRIVER node too unless --no-driver.
    Plant {
        /// Built-in scenario or a scenario file (its length, initial SOC, driver inputs).
        scenario: String,
        /// The interface.
        #[arg(long)]
        can: String,
        /// Lockstep with the ECU (PLANT_Sync / ECU_SyncAck): deterministic, as fast as the ECU answers.
        #[arg(long)]
        lockstep: bool,
        /// Leave the DRIVER frames to another node (console, replayed trace).
        #[arg(long)]
        no_driver: bool,
        /// candump-format trace of every frame sent and received.
        #[arg(long)]
        log: Option<PathBuf>,
        /// CSV of the run (every 10 ms).
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Run under SCHED_FIFO at this priority (1-99), ahead of ordinary processes.
        #[arg(long)]
        rt_priority: Option<i32>,
        /// Lockstep: the trace's time of simulated 0 (real time uses the wall clock).
        #[command(flatten)]
        clock: ClockArgs,
        #[command(flatten)]
        vehicle: VehicleArgs,
    },
    /// Firmware in the loop: the ECU's own Cortex-M4 image on QEMU's emulated Arm MPS2 AN386 (its CAN an SLCAN link on UART0) against the plant, for a scenario. Starts the emulator, runs, stops it. In lockstep (the default) the trace is the one `hev plant --lockstep` writes against `hev ecu --lockstep` on vcan0, byte for byte; with --realtime the plant keeps the wall clock and the image its SysTick, and a link lost mid-run leaves the plant running into its safe defaults (reported). Exits 1 naming the part that failed (emulator, image, link, unanswered ticks).
    Fil {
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
        #[command(flatten)]
        clock: ClockArgs,
        #[command(flatten)]
        vehicle: VehicleArgs,
    },
    /// The paper's Figs. 7-9 and Table 2 from closed-loop runs, with the
    /// analytical checks: report.html, report.md, PNG plots and CSVs.
    Report {
        /// Folder.
        #[arg(long, default_value = "out/report")]
        out: PathBuf,
        /// A recorded candump trace (hev run --log, hev plant --log, candump
        /// -L on vcan0 or can0) to decode and plot instead of the paper's
        /// runs: trace.png, trace.md and traffic.csv (per message: count,
        /// rate, period, jitter, longest gap, E2E failures).
        #[arg(long)]
        from: Option<PathBuf>,
        #[command(flatten)]
        vehicle: VehicleArgs,
    },
    /// Drive and watch the car live in the terminal: on a SocketCAN
    /// interface (--can vcan0), or on an in-process ECU + plant it starts.
    Console {
        /// The interface; without it the console starts the ECU and plant in process.
        #[arg(long)]
        can: Option<String>,
        /// Writes the driver frames it sends (candump format), for replay.
        #[arg(long)]
        record_inputs: Option<PathBuf>,
        /// In process: the battery's SOC at the start.
        #[arg(long, default_value_t = 50.0)]
        initial_soc_pct: f64,
    },
    /// Bus load of the DBC's schedule at 500 kbit/s and 1 Mbit/s.
    Busload,
    /// The checks that could fail, on a vehicle: energy balances recomputed
    /// from the logged signals, closed forms (top speed, converter stall, MG
    /// no-load, coast-down), step halving. Each with its tolerance; exits 1
    /// if any fails (try plant/vehicles/broken/tr3.toml).
    Audit {
        #[command(flatten)]
        vehicle: VehicleArgs,
    },
    /// Fuel economy on the EPA's cycles: UDDS (city) and HWFET (highway),
    /// the hybrid (ECU in AUTO, its rules), the hybrid with the ECMS
    /// strategy, and the same car as a conventional one (ICE only), closed loop; raw, SAE J1711-corrected and EPA combined
    /// figures, tracking against the EPA's ±2 mph / ±1 s tolerance. Prints
    /// the table and writes OUT/cycles.csv and each run's CSV.
    Cycles {
        /// The cycles: udds, hwfet or time_s,speed_mps CSV files.
        #[arg(default_values_t = ["udds".to_string(), "hwfet".to_string()])]
        cycles: Vec<String>,
        /// SOC at the start of each run.
        #[arg(long, default_value_t = hev_sim::scenario::CYCLE_INITIAL_SOC_PCT)]
        initial_soc_pct: f64,
        /// The ECMS car's equivalence factor at the target SOC (J of fuel
        /// per J of battery; default the calibration's).
        #[arg(long)]
        ecms_equivalence_factor: Option<f64>,
        /// Folder for the CSVs.
        #[arg(long, default_value = "out")]
        out: PathBuf,
        #[command(flatten)]
        vehicle: VehicleArgs,
    },
    /// A sweep: scenarios times a grid or Latin hypercube over --set keys
    /// (a TOML file, see docs/sweeps.md), one closed-loop run each, on all
    /// cores. Writes a Parquet table of summaries, one row per run keyed by
    /// a hash of its parameters; a rerun keeps the rows there and makes
    /// only the missing runs. A run that fails is a row with its error.
    Sweep {
        /// The sweep file.
        spec: PathBuf,
        /// The table.
        #[arg(long, default_value = "out/sweep.parquet")]
        out: PathBuf,
        /// Threads (default: every core).
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// Spreads the runs over a Dask cluster (its scheduler's address,
        /// tcp://HOST:PORT) through the Python package hevrig: the Python of
        /// $HEV_PYTHON (default .venv/bin/python, as ci/setup makes it).
        #[arg(long)]
        dask: Option<String>,
    },
}

/// Why a command failed; [`CliError::exit_code`] tells usage from failure.
#[derive(Debug, thiserror::Error)]
enum CliError {
    #[error("{0}")]
    Usage(String),
    #[error(transparent)]
    Vehicle(#[from] hev_plant::load::LoadError),
    #[error(transparent)]
    Scenario(#[from] hev_sim::ScenarioError),
    #[error("{path}: {source}")]
    Input { path: PathBuf, source: std::io::Error },
    #[error("{path}: {source}")]
    Output { path: PathBuf, source: std::io::Error },
    #[error("{failed} of {total} checks failed")]
    Audit { failed: usize, total: usize },
    #[error("{count} line(s) not {what}")]
    Lines { count: u64, what: &'static str },
    #[error(transparent)]
    Sim(#[from] hev_sim::SimError),
    #[error("{0}")]
    Step(#[from] hev_plant::StepError),
    #[error(transparent)]
    Host(#[from] hev_host::HostError),
    #[error(transparent)]
    Report(#[from] hev_report::ReportError),
    #[error(transparent)]
    Console(#[from] hev_console::ConsoleError),
    #[error(transparent)]
    SweepSpec(#[from] hev_sweep::SpecError),
    #[error(transparent)]
    SweepTable(#[from] hev_sweep::TableError),
}

impl CliError {
    /// 2 for what the user gave (options, files, values), 1 for failures.
    fn exit_code(&self) -> u8 {
        match self {
            CliError::Usage(_)
            | CliError::Vehicle(_)
            | CliError::Scenario(_)
            | CliError::Input { .. }
            | CliError::SweepSpec(_) => 2,
            _ => 1,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let name = match &cli.cmd {
        Cmd::Run { .. } => "run",
        Cmd::Decode { .. } => "decode",
        Cmd::Encode { .. } => "encode",
        Cmd::Ecu { .. } => "ecu",
        Cmd::Plant { .. } => "plant",
        Cmd::Fil { .. } => "fil",
        Cmd::Report { .. } => "report",
        Cmd::Console { .. } => "console",
        Cmd::Busload => "busload",
        Cmd::Audit { .. } => "audit",
        Cmd::Cycles { .. } => "cycles",
        Cmd::Sweep { .. } => "sweep",
    };
    match dispatch(cli.cmd) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hev {name}: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

fn dispatch(cmd: Cmd) -> Result<(), CliError> {
    match cmd {
        Cmd::Run { scenario, out, log, realtime, handshake, open_loop, duration_s, channel, clock, vehicle } => {
            let params = vehicle.load()?;
            if open_loop {
                run_open_loop(&scenario, &out, duration_s, &params)
            } else {
                if duration_s.is_some() {
                    return Err(CliError::Usage(
                        "--duration-s is for --open-loop; a scenario sets its own length".into(),
                    ));
                }
                let trace = log.then(|| clock.t0_us()).transpose()?.map(|t0| (t0, channel.as_str(), handshake));
                run(&scenario, &out, trace, realtime, &params)
            }
        }
        Cmd::Decode { file, json } => lines::decode(file.as_deref(), json),
        Cmd::Encode { e2e } => lines::encode(e2e),
        Cmd::Console { can, record_inputs, initial_soc_pct } => console(can, record_inputs, initial_soc_pct),
        Cmd::Report { out, from: Some(trace), .. } => report_trace(&trace, &out),
        Cmd::Report { out, from: None, vehicle } => report(&out, &vehicle.load()?),
        Cmd::Fil { scenario, image, qemu, log, csv, channel, icount, realtime, clock, vehicle } => {
            let params = vehicle.load()?;
            let t0_us = clock.t0_us()?;
            hev_host::stop_on_signals();
            let timing = if realtime { Timing::RealTime } else { Timing::Lockstep };
            fil(&scenario, &image, (&qemu, icount, timing), &channel, PlantFiles { log, csv, t0_us }, &params)
        }
        Cmd::Plant { scenario, can, lockstep, no_driver, log, csv, rt_priority, clock, vehicle } => {
            let params = vehicle.load()?;
            let t0_us = clock.t0_us()?;
            rt_priority.map(hev_host::pacing::set_realtime_priority).transpose().map_err(CliError::Usage)?;
            hev_host::stop_on_signals();
            plant(&scenario, &can, lockstep, !no_driver, PlantFiles { log, csv, t0_us }, &params)
        }
        Cmd::Ecu { can, duration_s, storage, lockstep, rt_priority } => {
            hev_host::stop_on_signals();
            rt_priority.map(hev_host::pacing::set_realtime_priority).transpose().map_err(CliError::Usage)?;
            let storage = storage.or_else(hev_host::storage::default_dir).ok_or_else(|| {
                CliError::Usage("no --storage DIR, and neither XDG_STATE_HOME nor HOME to keep the records in".into())
            })?;
            ecu(&can, duration_s, &storage, lockstep)
        }
        Cmd::Audit { vehicle } => audit(&vehicle.load()?),
        Cmd::Cycles { cycles, initial_soc_pct, ecms_equivalence_factor, out, vehicle } => {
            run_cycles(&cycles, initial_soc_pct, ecms_equivalence_factor, &out, &vehicle.load()?)
        }
        Cmd::Sweep { spec, out, jobs, dask: None } => sweep(&spec, &out, jobs),
        Cmd::Sweep { spec, out, jobs, dask: Some(address) } => sweep_on_dask(&spec, &out, jobs, &address),
        Cmd::Busload => {
            println!("{:<22} {:>5} {:>6} {:>5} {:>9}", "message", "id", "cycle", "bits", "bit/s");
            for r in busload::rows() {
                println!("{:<22} 0x{:03X} {:>4}ms {:>5} {:>9.0}", r.name, r.id, r.cycle_ms, r.bits, r.bits_per_s);
            }
            println!("worst-case bit stuffing, every cyclic frame at its GenMsgCycleTime");
            println!("load at 500 kbit/s: {:.1} %", busload::load(500_000.0) * 100.0);
            println!("load at 1 Mbit/s:   {:.1} %", busload::load(1_000_000.0) * 100.0);
            Ok(())
        }
    }
}

fn sweep(spec: &Path, out: &Path, jobs: usize) -> Result<(), CliError> {
    let spec = hev_sweep::SweepSpec::load(spec)?;
    let total = spec.scenarios.len() * spec.points.len();
    let t0 = std::time::Instant::now();
    let bar = indicatif::ProgressBar::new(total as u64);
    let done =
        hev_sweep::run_local(&spec, out, jobs, std::time::Duration::from_secs(5), |n, _| bar.set_position(n as u64))?;
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    println!(
        "hev sweep: {} runs: {} kept from {}, {} made ({} failed, their rows say why) in {wall:.1} s ({:.1} runs/s); table {}",
        total,
        done.kept,
        out.display(),
        done.ran,
        done.failed,
        done.ran as f64 / wall.max(1e-9),
        out.display()
    );
    Ok(())
}

/// `hev sweep --dask`: the Python package runs the sweep on the cluster.
fn sweep_on_dask(spec: &Path, out: &Path, jobs: usize, address: &str) -> Result<(), CliError> {
    // Refuse a bad sweep file here, with the same words as a local sweep.
    hev_sweep::SweepSpec::load(spec)?;
    let python = std::env::var_os("HEV_PYTHON").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(".venv/bin/python"));
    let status = std::process::Command::new(&python)
        .args(["-m", "hevrig", "sweep"])
        .arg(spec)
        .arg("--out")
        .arg(out)
        .args(["--dask", address, "--jobs", &jobs.to_string()])
        .status()
        .map_err(|e| {
            CliError::Usage(format!(
                "--dask runs the Python package hevrig with {} ({e}): run ci/setup, or set HEV_PYTHON to a Python that has hevrig",
                python.display()
            ))
        })?;
    if status.success() { Ok(()) } else { Err(CliError::Usage(format!("the Dask sweep failed ({status})"))) }
}

fn create(path: &Path) -> Result<BufWriter<File>, CliError> {
    File::create(path).map(BufWriter::new).map_err(|source| CliError::Output { path: path.to_path_buf(), source })
}

fn write_samples(path: &Path, samples: &[hev_plant::Sample]) -> Result<(), CliError> {
    let w = create(path)?;
    write_csv(w, samples).map_err(|source| CliError::Output { path: path.to_path_buf(), source })
}

fn audit(params: &VehicleParams) -> Result<(), CliError> {
    let checks = hev_plant::audit::all(params)?;
    println!("{}", hev_plant::audit::HEADER);
    for c in &checks {
        println!("{c}");
    }
    for c in &checks {
        println!("  {}: {}", c.name, c.reason);
    }
    let failed = checks.iter().filter(|c| !c.pass).count();
    if failed > 0 { Err(CliError::Audit { failed, total: checks.len() }) } else { Ok(()) }
}

fn ecu(can: &str, duration_s: Option<f64>, storage: &Path, lockstep: bool) -> Result<(), CliError> {
    let duration = duration_s
        .map(|d| hev_host::pacing::duration_from_s("--duration-s", d))
        .transpose()
        .map_err(CliError::Usage)?;
    let r = hev_host::ecu_host::run(can, storage, duration, lockstep)?;
    println!(
        "hev ecu on {can}: {} steps, {} frames in, {} out ({} refused), {} dropped by the kernel, mode {:?}, {} DTCs, step lateness p50 {} us p99 {} us max {} us, per step {:.1} socket calls and {:.1} wake-ups",
        r.steps,
        r.received,
        r.sent,
        r.send_failed,
        r.kernel_drops,
        r.mode,
        r.dtcs,
        r.lateness_us.0,
        r.lateness_us.1,
        r.lateness_us.2,
        r.socket_calls as f64 / r.steps.max(1) as f64,
        r.wakeups as f64 / r.steps.max(1) as f64,
    );
    Ok(())
}

const SUMMARY_HEADER: &str = "run               engine        MG    vehicle       SOC         fuel     g/kWh     km/L    g/kWh*   km/L*  battery  modes";

/// What the summary's starred columns mean.
const SUMMARY_FOOTER: &str = "  * fuel corrected for the battery's net energy (SAE J1711: raw if within 1 % of the fuel energy, else the \
     fuel to put it back at the run's engine efficiency and the charge-path efficiency of steady Charging, eta_chg); \
     battery: net energy drawn from the cells";

/// One line of the summary: settled values, Table 2's figures raw and
/// corrected for the charge balance, the mode sequence.
fn summary_line(name: &str, r: &hev_plant::runs::RunResult, modes: &[&str], eta_chg: f64) -> String {
    let s = summarise(r);
    let e = &r.plant.params().engine;
    let c = s.corrected(eta_chg, e.fuel_density_g_per_l, e.fuel_lower_heating_value_mj_per_kg);
    let mut seq: Vec<&str> = Vec::new();
    for m in modes {
        if seq.last() != Some(m) {
            seq.push(m);
        }
    }
    let opt = |v: Option<f64>, p: usize| v.map(|x| format!("{x:.p$}")).unwrap_or_else(|| "-".into());
    let km_per_l = if s.rolled_back { "rolled back".to_string() } else { opt(s.mileage_km_per_l, 2) };
    format!(
        "{:<14} {:>5.0} rpm {:>5.0} rpm {:>6.1} km/h {:>4.1}->{:<4.1} {:>8.1} g {:>9} {:>8} {:>9} {:>7} {:>5.0} kJ  {}",
        name,
        s.settled_engine_speed_rpm,
        s.settled_mg_speed_rpm,
        s.final_vehicle_speed_kph,
        s.soc_start_pct,
        s.soc_end_pct,
        s.fuel_used_g,
        opt(s.fuel_consumption_g_per_kwh, 1),
        km_per_l,
        opt(c.fuel_consumption_g_per_kwh, 1),
        opt(c.mileage_km_per_l, 2),
        s.battery_net_kwh * 3600.0,
        seq.join(" > ")
    )
}

fn run(
    which: &str,
    out: &Path,
    log: Option<(u64, &str, bool)>,
    realtime: bool,
    params: &VehicleParams,
) -> Result<(), CliError> {
    let names: Vec<String> =
        if which == "all" { BUILT_IN.iter().map(|(n, _)| n.to_string()).collect() } else { vec![which.to_string()] };
    let scenarios = names.iter().map(|n| Scenario::load(n)).collect::<Result<Vec<_>, _>>()?;
    std::fs::create_dir_all(out).map_err(|source| CliError::Output { path: out.to_path_buf(), source })?;
    let eta_chg = hev_sim::open_loop::charge_path_efficiency(params)?;
    println!("{SUMMARY_HEADER}");
    for sc in scenarios {
        let mut trace = if log.is_some() { Some(create(&out.join(format!("{}.log", sc.name)))?) } else { None };
        let t0 = std::time::Instant::now();
        let tr = trace.as_mut().zip(log).map(|(w, (t0_us, channel, handshake))| closed_loop::Trace {
            out: w as &mut dyn Write,
            t0_us,
            channel,
            handshake,
        });
        let r = closed_loop::run(&sc, params, tr, realtime)?;
        if let Some(w) = trace.as_mut() {
            w.flush().map_err(|source| CliError::Output { path: out.join(format!("{}.log", sc.name)), source })?;
        }
        let wall = t0.elapsed().as_secs_f64();
        let csv = out.join(format!("{}.csv", sc.name));
        write_samples(&csv, &r.result.samples)?;
        let s = summarise(&r.result);
        let modes: Vec<&str> = r.modes.iter().map(|m| m.name()).collect();
        println!("{}", summary_line(&sc.name, &r.result, &modes, eta_chg));
        if let Some(c) = &sc.speed_trace {
            let p = if sc.mode_request == "AUTO" {
                hev_sim::cycle_results::Powertrain::Hybrid
            } else {
                hev_sim::cycle_results::Powertrain::Conventional
            };
            let j = hev_sim::cycle_results::judge(c, p, &r, params, eta_chg);
            let t = j.tracking;
            println!(
                "  {}: EPA tolerance (±2 mph within ±1 s): {} violations, {:.1} s outside; speed error max {:.2} m/s, rms {:.2} m/s; {} mode switches",
                sc.name, t.violations, t.violation_s, t.max_abs_error_mps, t.rms_error_mps, j.mode_switches
            );
        }
        eprintln!(
            "  {}: {} frames, {:.0}x real time, energy residual {:.1e}, csv {}",
            sc.name,
            r.frames,
            sc.duration_s / wall,
            s.energy_residual_rel,
            csv.display()
        );
        if realtime {
            let (p50, p99, max) = r.lateness_us;
            println!("  {}: real time, 10 ms tick lateness p50 {p50} us, p99 {p99} us, max {max} us", sc.name);
        }
    }
    println!("{SUMMARY_FOOTER} (eta_chg = {eta_chg:.3})");
    Ok(())
}

fn run_cycles(
    cycles: &[String],
    initial_soc_pct: f64,
    ecms_factor: Option<f64>,
    out: &Path,
    params: &VehicleParams,
) -> Result<(), CliError> {
    use hev_sim::cycle_results::{self, Powertrain};
    if !(0.0..=100.0).contains(&initial_soc_pct) {
        return Err(CliError::Usage(format!("--initial-soc-pct must be in [0, 100], not {initial_soc_pct}")));
    }
    if let Some(f) = ecms_factor.filter(|f| !(f.is_finite() && (0.0..=100.0).contains(f))) {
        return Err(CliError::Usage(format!("--ecms-equivalence-factor must be in [0, 100], not {f}")));
    }
    let traces = cycles
        .iter()
        .map(|c| hev_sim::cycle::Cycle::load(c).map_err(|e| CliError::Scenario(e.into())))
        .collect::<Result<Vec<_>, _>>()?;
    std::fs::create_dir_all(out).map_err(|source| CliError::Output { path: out.to_path_buf(), source })?;
    let eta_chg = hev_sim::open_loop::charge_path_efficiency(params)?;
    let mut results = Vec::new();
    for c in &traces {
        for p in Powertrain::ALL {
            let t0 = std::time::Instant::now();
            let sc = cycle_results::scenario(c, p, initial_soc_pct);
            let mut cal = p.calibration();
            if let (Powertrain::HybridEcms, Some(f)) = (p, ecms_factor) {
                cal.ecms_equivalence_factor = f as f32;
            }
            let (res, r) = cycle_results::run_calibrated(&sc, p, cal, params, eta_chg)?;
            let csv = out.join(format!("{}-{}.csv", c.name, p.name()));
            write_samples(&csv, &r.result.samples)?;
            eprintln!(
                "  {} {}: {:.0}x real time, csv {}",
                c.name,
                p.name(),
                sc.duration_s / t0.elapsed().as_secs_f64(),
                csv.display()
            );
            results.push(res);
        }
    }
    print!("{}", cycle_results::to_table(&results));
    let path = out.join("cycles.csv");
    std::fs::write(&path, cycle_results::to_csv(&results)).map_err(|source| CliError::Output { path, source })?;
    Ok(())
}

/// The paper's runs with Table 1's settings straight on the plant.
fn run_open_loop(which: &str, out: &Path, duration_s: Option<f64>, params: &VehicleParams) -> Result<(), CliError> {
    let runs: Vec<PaperRun> = if which == "all" {
        PaperRun::ALL.to_vec()
    } else {
        vec![PaperRun::from_name(which).ok_or_else(|| {
            CliError::Usage(format!("--open-loop runs engine-drive, recharge or synergy, not {which:?}"))
        })?]
    };
    if let Some(d) = duration_s
        && !(d.is_finite() && d > 0.0 && d <= 36_000.0)
    {
        return Err(CliError::Usage(format!("--duration-s must be in (0, 36000], is {d}")));
    }
    std::fs::create_dir_all(out).map_err(|source| CliError::Output { path: out.to_path_buf(), source })?;
    let eta_chg = hev_sim::open_loop::charge_path_efficiency(params)?;
    println!("{SUMMARY_HEADER}");
    for run in runs {
        let r = run.run(params, duration_s.unwrap_or(run.default_duration_s()))?;
        write_samples(&out.join(format!("{}-open-loop.csv", run.name())), &r.samples)?;
        let modes = [run.mode().name()];
        println!("{}", summary_line(run.name(), &r, &modes, eta_chg));
        let s = summarise(&r);
        eprintln!(
            "  {}: open loop, xi = {}, energy residual {:.1e}",
            run.name(),
            params.psd.ring_to_sun_ratio,
            s.energy_residual_rel
        );
    }
    println!("{SUMMARY_FOOTER} (eta_chg = {eta_chg:.3})");
    Ok(())
}

/// What `hev plant` writes: its trace (with its clock) and its CSV.
struct PlantFiles {
    log: Option<PathBuf>,
    csv: Option<PathBuf>,
    t0_us: u64,
}

fn plant(
    scenario: &str,
    can: &str,
    lockstep: bool,
    drive: bool,
    files: PlantFiles,
    params: &VehicleParams,
) -> Result<(), CliError> {
    let sc = Scenario::load(scenario)?;
    let mut trace = files.open_trace()?;
    let r = hev_host::plant_host::run(PlantHostOptions {
        iface: can,
        channel: can,
        scenario: &sc,
        drive,
        timing: if lockstep { Timing::Lockstep } else { Timing::RealTime },
        params,
        log: trace.as_mut().map(|w| w as &mut dyn Write),
        t0_us: files.t0_us,
        ack_timeout: std::time::Duration::from_millis(200),
    })?;
    files.flush_trace(trace)?;
    print_plant_run(&sc, &r, files.csv.as_deref(), can, lockstep, params)
}

/// The firmware image in the loop (hev_host::fil).
fn fil(
    scenario: &str,
    image: &Path,
    (qemu, icount, timing): (&str, bool, Timing),
    channel: &str,
    files: PlantFiles,
    params: &VehicleParams,
) -> Result<(), CliError> {
    let sc = Scenario::load(scenario)?;
    let mut trace = files.open_trace()?;
    let plant = PlantHostOptions {
        iface: "the firmware image",
        channel,
        scenario: &sc,
        drive: true,
        timing,
        params,
        log: trace.as_mut().map(|w| w as &mut dyn Write),
        t0_us: files.t0_us,
        // the emulated chip answers more slowly than a process
        ack_timeout: std::time::Duration::from_millis(1000),
    };
    let r = hev_host::fil::run(hev_host::fil::FilOptions { image, qemu, icount, plant })?;
    files.flush_trace(trace)?;
    let lockstep = timing == Timing::Lockstep;
    print_plant_run(&sc, &r.plant, files.csv.as_deref(), "the image's SLCAN link", lockstep, params)?;
    println!("SLCAN lines refused on the link: {}", r.refused);
    for line in &r.image_output {
        println!("image: {line}");
    }
    if let Some(loss) = &r.plant.link_lost {
        let ms = |t: Option<u64>| t.map_or_else(|| "never".to_string(), |t| format!("{} ms", t));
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

impl PlantFiles {
    /// The trace, if `--log` asked for one.
    fn open_trace(&self) -> Result<Option<BufWriter<File>>, CliError> {
        self.log.as_deref().map(create).transpose()
    }

    /// Writes out what the trace holds.
    fn flush_trace(&self, trace: Option<BufWriter<File>>) -> Result<(), CliError> {
        if let (Some(mut w), Some(path)) = (trace, self.log.as_ref()) {
            w.flush().map_err(|source| CliError::Output { path: path.clone(), source })?;
        }
        Ok(())
    }
}

/// A plant process's report: its CSV, the run's summary line and the bus's.
fn print_plant_run(
    sc: &Scenario,
    r: &hev_host::plant_host::PlantRun,
    csv: Option<&Path>,
    can: &str,
    lockstep: bool,
    params: &VehicleParams,
) -> Result<(), CliError> {
    if let Some(path) = csv {
        write_samples(path, &r.result.samples)?;
    }
    let modes: Vec<&str> = r.modes.iter().map(String::as_str).collect();
    let eta_chg = hev_sim::open_loop::charge_path_efficiency(params)?;
    println!("{SUMMARY_HEADER}");
    println!("{}", summary_line(&sc.name, &r.result, &modes, eta_chg));
    // simulated time reached (a run stopped by a signal ends early) over wall time
    let simulated_s = r.result.samples.last().map_or(0.0, |x| x.time_s);
    let speed = simulated_s / r.wall_s;
    if lockstep {
        println!(
            "lockstep on {can}: {speed:.1}x real time, {} frames out, {} in, {} dropped by the kernel, {} ticks unanswered, sync round trip p50 {} us p99 {} us max {} us, per tick {:.1} socket calls and {:.1} wake-ups",
            r.frames_sent,
            r.frames_received,
            r.kernel_drops,
            r.ack_timeouts,
            r.round_trip_us.0,
            r.round_trip_us.1,
            r.round_trip_us.2,
            r.socket_calls as f64 / r.ticks.max(1) as f64,
            r.wakeups as f64 / r.ticks.max(1) as f64,
        );
    } else {
        println!(
            "real time on {can}: {} frames out, {} in, {} dropped by the kernel, tick lateness p50 {} us p99 {} us max {} us, {} deadline misses",
            r.frames_sent,
            r.frames_received,
            r.kernel_drops,
            r.lateness_us.0,
            r.lateness_us.1,
            r.lateness_us.2,
            r.deadline_misses
        );
    }
    Ok(())
}

fn report_trace(trace: &Path, out: &Path) -> Result<(), CliError> {
    if let Err(source) = std::fs::metadata(trace) {
        return Err(CliError::Input { path: trace.to_path_buf(), source });
    }
    let r = hev_report::trace::write(trace, out)?;
    println!("report: {} ({:.3} s of trace)", r.dir.join("trace.md").display(), r.duration_s);
    println!(
        "{:<6} {:<22} {:>7} {:>9} {:>10} {:>9} {:>9} {:>5}",
        "id", "message", "frames", "rate", "period", "jitter", "max gap", "E2E"
    );
    for (id, t) in &r.traffic {
        println!(
            "0x{id:03X}  {:<22} {:>7} {:>6.1} Hz {:>7.2} ms {:>6.3} ms {:>6.1} ms {:>5}",
            t.name, t.count, t.rate_hz, t.mean_period_ms, t.jitter_ms, t.max_gap_ms, t.e2e_failures
        );
    }
    if r.not_decoded_count > 0 {
        eprintln!("{} line(s) not decoded; the first:", r.not_decoded_count);
        for (n, why) in &r.not_decoded {
            eprintln!("  line {n}: {why}");
        }
    }
    Ok(())
}

fn report(out: &Path, params: &VehicleParams) -> Result<(), CliError> {
    let bar = indicatif::ProgressBar::new(6);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed:>4} [{bar:30}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let r = hev_report::write(out, params, |what| {
        bar.set_message(what.to_string());
        bar.inc(1);
    });
    bar.finish_and_clear();
    let r = r?;
    println!("report: {}", r.dir.join("report.html").display());
    for (name, s) in &r.runs {
        println!(
            "  {name:<13} engine {:>5.0} rpm  MG {:>5.0} rpm  vehicle {:>5.1} km/h  SOC {:.1} -> {:.1} %",
            s.settled_engine_speed_rpm,
            s.settled_mg_speed_rpm,
            s.final_vehicle_speed_kph,
            s.soc_start_pct,
            s.soc_end_pct
        );
    }
    println!(
        "  Fig. 8 MG speed: {:.0} rpm with xi = 2, {:.0} rpm with xi = 2.5 (paper: 3850)",
        r.fig8_mg_rpm.0, r.fig8_mg_rpm.1
    );
    println!("  Table 2          g/kWh paper / rig     km/L paper / rig");
    for ((n, pg, pk), (_, g, k)) in hev_report::PAPER_TABLE2.iter().zip(&r.table2) {
        println!("  {n:<14} {pg:>9.1} / {g:<9.1} {pk:>8.2} / {k:.2}");
    }
    for c in &r.checks {
        println!("  check: {} -> {} (error {})", c.name, c.simulated, c.error);
    }
    Ok(())
}

fn console(can: Option<String>, record_inputs: Option<PathBuf>, initial_soc_pct: f64) -> Result<(), CliError> {
    use hev_console::{Console, InProcessBus};
    if !(0.0..=100.0).contains(&initial_soc_pct) {
        return Err(CliError::Usage("--initial-soc-pct must be in [0, 100]".into()));
    }
    let rec = record_inputs
        .as_ref()
        .map(|p| File::create(p).map_err(|source| CliError::Input { path: p.clone(), source }))
        .transpose()?;
    match can {
        Some(iface) => {
            use hev_host::socket::{Accept, SocketBus, Wait};
            let bus = SocketBus::open(&iface, Accept::All, Wait::NonBlocking).map_err(hev_host::HostError::from)?;
            hev_console::run(Console::new(bus, &iface, rec))?;
        }
        None => {
            let bus = InProcessBus::new(&VehicleParams::paper(), initial_soc_pct)?;
            // Its traces name vcan0, where `canplayer` would replay them.
            hev_console::run(Console::new(bus, "in-process rig", rec).with_trace_channel("vcan0"))?;
        }
    }
    Ok(())
}
