//! `hev`: the HEV rig.
use std::fs::File;
use std::io::{self, BufRead, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use hev_plant::VehicleParams;
use hev_plant::runs::{summarise, write_csv};
use hev_protocol::{DecodeError, Message, e2e};
use hev_rig::{busload, candump, closed_loop, scenario::Scenario};

#[derive(Parser)]
#[command(name = "hev", about = "HEV hardware-in-the-loop rig: ECU firmware + plant model over CAN")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Runs scenarios closed loop (ECU + plant) on the in-process bus.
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
        /// Vehicle file (default: the paper's).
        #[arg(long)]
        vehicle: Option<PathBuf>,
        /// Parameter overrides, section.key=value.
        #[arg(long = "set")]
        sets: Vec<String>,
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
    /// out are 0. E2E fields are written as given (no protection added).
    Encode,
    /// Runs the ECU firmware on a SocketCAN interface (e.g. vcan0), real time.
    Ecu {
        /// The interface.
        #[arg(long)]
        can: String,
        /// Stops after this long (default: runs until killed).
        #[arg(long)]
        duration_s: Option<f64>,
        /// Folder for the calibration and fault memory records.
        #[arg(long, default_value = "ecu-nvm")]
        storage: PathBuf,
        /// Step on each PLANT_Sync at its simulated time instead of the wall clock.
        #[arg(long)]
        lockstep: bool,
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
        /// Vehicle file (default: the paper's).
        #[arg(long)]
        vehicle: Option<PathBuf>,
        /// Parameter overrides, section.key=value.
        #[arg(long = "set")]
        sets: Vec<String>,
    },
    /// The paper's Figs. 7-9 and Table 2 from closed-loop runs, with the
    /// analytical checks: report.html, report.md, PNG plots and CSVs.
    Report {
        /// Folder.
        #[arg(long, default_value = "report")]
        out: PathBuf,
        /// Vehicle file (default: the paper's).
        #[arg(long)]
        vehicle: Option<PathBuf>,
        /// Parameter overrides, section.key=value.
        #[arg(long = "set")]
        sets: Vec<String>,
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
}

fn main() -> ExitCode {
    match Cli::parse().cmd {
        Cmd::Run { scenario, out, log, realtime, vehicle, sets } => run(&scenario, &out, log, realtime, vehicle, &sets),
        Cmd::Decode { file, json } => decode(file, json),
        Cmd::Encode => encode(),
        Cmd::Console { can, record_inputs, initial_soc_pct } => console(can, record_inputs, initial_soc_pct),
        Cmd::Report { out, vehicle, sets } => report(&out, vehicle, &sets),
        Cmd::Plant { scenario, can, lockstep, no_driver, log, csv, vehicle, sets } => {
            plant(&scenario, &can, lockstep, !no_driver, log, csv, vehicle, &sets)
        }
        Cmd::Ecu { can, duration_s, storage, lockstep } => {
            let duration = match duration_s {
                Some(d) if d.is_finite() && d > 0.0 => Some(std::time::Duration::from_secs_f64(d)),
                Some(d) => {
                    eprintln!("hev ecu: --duration-s must be a positive number, is {d}");
                    return ExitCode::from(2);
                }
                None => None,
            };
            match hev_rig::ecu_host::run(&can, &storage, duration, lockstep) {
                Ok(r) => {
                    println!(
                        "hev ecu on {can}: {} steps, {} frames in, {} out ({} refused), mode {:?}, {} DTCs, step lateness p50 {} us p99 {} us max {} us",
                        r.steps,
                        r.received,
                        r.sent,
                        r.send_failed,
                        r.mode,
                        r.dtcs,
                        r.lateness_us.0,
                        r.lateness_us.1,
                        r.lateness_us.2
                    );
                    ExitCode::SUCCESS
                }
                Err(e) => {
                    eprintln!("hev ecu: {e}");
                    ExitCode::FAILURE
                }
            }
        }
        Cmd::Busload => {
            println!("{:<22} {:>5} {:>6} {:>5} {:>9}", "message", "id", "cycle", "bits", "bit/s");
            for r in busload::rows() {
                println!("{:<22} 0x{:03X} {:>4}ms {:>5} {:>9.0}", r.name, r.id, r.cycle_ms, r.bits, r.bits_per_s);
            }
            println!("worst-case bit stuffing, every cyclic frame at its GenMsgCycleTime");
            println!("load at 500 kbit/s: {:.1} %", busload::load(500_000.0) * 100.0);
            println!("load at 1 Mbit/s:   {:.1} %", busload::load(1_000_000.0) * 100.0);
            ExitCode::SUCCESS
        }
    }
}

const SUMMARY_HEADER: &str =
    "run               engine        MG    vehicle       SOC         fuel     g/kWh     km/L  modes";

/// One line of the summary: settled values, Table 2's figures, the mode sequence.
fn summary_line(name: &str, r: &hev_plant::runs::RunResult, modes: &[&str]) -> String {
    let s = summarise(r);
    let mut seq: Vec<&str> = Vec::new();
    for m in modes {
        if seq.last() != Some(m) {
            seq.push(m);
        }
    }
    let opt = |v: Option<f64>, p: usize| v.map(|x| format!("{x:.p$}")).unwrap_or_else(|| "-".into());
    format!(
        "{:<14} {:>5.0} rpm {:>5.0} rpm {:>6.1} km/h {:>4.1}->{:<4.1} {:>8.1} g {:>9} {:>8}  {}",
        name,
        s.settled_engine_speed_rpm,
        s.settled_mg_speed_rpm,
        s.final_vehicle_speed_kph,
        s.soc_start_pct,
        s.soc_end_pct,
        s.fuel_used_g,
        opt(s.fuel_consumption_g_per_kwh, 1),
        opt(s.mileage_km_per_l, 2),
        seq.join(" > ")
    )
}

fn run(which: &str, out: &PathBuf, log: bool, realtime: bool, vehicle: Option<PathBuf>, sets: &[String]) -> ExitCode {
    let params = match hev_plant::load::load_vehicle(vehicle.as_deref(), sets) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("hev: {e}");
            return ExitCode::from(2);
        }
    };
    let names: Vec<String> = if which == "all" {
        hev_rig::scenario::BUILT_IN.iter().map(|(n, _)| n.to_string()).collect()
    } else {
        vec![which.to_string()]
    };
    if let Err(e) = std::fs::create_dir_all(out) {
        eprintln!("hev: {}: {e}", out.display());
        return ExitCode::FAILURE;
    }
    println!("{SUMMARY_HEADER}");
    for name in names {
        let sc = match Scenario::load(&name) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("hev: {e}");
                return ExitCode::from(2);
            }
        };
        let mut trace = if log {
            match File::create(out.join(format!("{}.log", sc.name))) {
                Ok(f) => Some(BufWriter::new(f)),
                Err(e) => {
                    eprintln!("hev: trace: {e}");
                    return ExitCode::FAILURE;
                }
            }
        } else {
            None
        };
        let t0 = std::time::Instant::now();
        let r = match closed_loop::run(&sc, &params, trace.as_mut().map(|w| w as &mut dyn Write), realtime) {
            Ok(r) => r,
            Err(e) => {
                eprintln!("hev: {}: {e}", sc.name);
                return ExitCode::FAILURE;
            }
        };
        let wall = t0.elapsed().as_secs_f64();
        let csv = out.join(format!("{}.csv", sc.name));
        if let Err(e) = File::create(&csv).and_then(|f| write_csv(BufWriter::new(f), &r.result.samples)) {
            eprintln!("hev: {}: {e}", csv.display());
            return ExitCode::FAILURE;
        }
        let s = summarise(&r.result);
        let modes: Vec<&str> = r.modes.iter().map(|m| m.name()).collect();
        println!("{}", summary_line(&sc.name, &r.result, &modes));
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
    ExitCode::SUCCESS
}

fn decode(file: Option<PathBuf>, json: bool) -> ExitCode {
    let input: Box<dyn BufRead> = match &file {
        Some(p) => match File::open(p) {
            Ok(f) => Box::new(io::BufReader::new(f)),
            Err(e) => {
                eprintln!("hev decode: {}: {e}", p.display());
                return ExitCode::from(2);
            }
        },
        None => Box::new(io::stdin().lock()),
    };
    let stdout = io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut receivers: std::collections::HashMap<u16, e2e::E2eReceiver> = Default::default();
    let mut bad = 0u64;
    for (n, line) in input.lines().enumerate() {
        let Ok(line) = line else {
            bad += 1;
            let _ = writeln!(out, "line {}: not UTF-8", n + 1);
            continue;
        };
        if line.trim().is_empty() {
            continue;
        }
        let f = match candump::parse_line(&line) {
            Ok(f) => f,
            Err(e) => {
                bad += 1;
                if json {
                    let _ = writeln!(out, "{}", serde_json::json!({"line": n + 1, "error": e}));
                } else {
                    let _ = writeln!(out, "line {}: {e}: {line}", n + 1);
                }
                continue;
            }
        };
        let t = f.time_us as f64 / 1e6;
        let decoded = if f.extended {
            Err(DecodeError::ExtendedId(f.id))
        } else {
            Message::decode_standard(f.id as u16, &f.data)
        };
        let m = match decoded {
            Ok(m) => m,
            Err(e) => {
                bad += 1;
                if json {
                    let _ = writeln!(out, "{}", serde_json::json!({"t": t, "id": f.id, "error": e.to_string()}));
                } else {
                    let _ = writeln!(out, "{t:.6} {:03X} {e}", f.id);
                }
                continue;
            }
        };
        let spec = m.spec();
        let bytes = m.as_bytes();
        let e2e_status = spec.e2e.map(|c| {
            let rx = receivers.entry(spec.id).or_insert_with(|| e2e::E2eReceiver::new(3));
            rx.check(c.data_id, bytes).map(|_| ()).map_err(|e| e.to_string())
        });
        let range_bad: Vec<&str> = spec.range_violations(bytes).map(|s| s.name).collect();
        if json {
            let mut sig = serde_json::Map::new();
            for s in spec.signals {
                let raw = s.get_raw(bytes);
                let v = match s.choice(raw) {
                    Some(name) => serde_json::Value::String(name.to_string()),
                    None => serde_json::json!(s.get_physical(bytes)),
                };
                sig.insert(s.name.to_string(), v);
            }
            let mut o = serde_json::json!({"t": t, "id": spec.id, "name": spec.name, "signals": sig});
            if let Some(Err(e)) = &e2e_status {
                o["e2e_error"] = serde_json::json!(e);
            }
            if !range_bad.is_empty() {
                o["range_error"] = serde_json::json!(range_bad);
            }
            let _ = writeln!(out, "{o}");
        } else {
            let mut line = format!("{t:.6} {:03X} {}", spec.id, spec.name);
            for s in spec.signals {
                let raw = s.get_raw(bytes);
                match s.choice(raw) {
                    Some(name) => line.push_str(&format!(" {}={name}", s.name)),
                    None => line.push_str(&format!(
                        " {}={}{}",
                        s.name,
                        s.get_physical(bytes),
                        if s.unit.is_empty() { String::new() } else { s.unit.to_string() }
                    )),
                }
            }
            if let Some(Err(e)) = &e2e_status {
                line.push_str(&format!(" [E2E: {e}]"));
            }
            if !range_bad.is_empty() {
                line.push_str(&format!(" [out of range: {}]", range_bad.join(",")));
            }
            let _ = writeln!(out, "{line}");
        }
    }
    let _ = out.flush();
    if bad > 0 {
        eprintln!("hev decode: {bad} line(s) not decoded");
    }
    ExitCode::SUCCESS
}

fn encode_one(v: &serde_json::Value) -> Result<(u16, [u8; 8]), String> {
    let name = v.get("name").and_then(|n| n.as_str()).ok_or("no \"name\"")?;
    let spec = hev_protocol::MESSAGES
        .iter()
        .find(|m| m.name == name)
        .ok_or_else(|| format!("no message {name:?} in the DBC"))?;
    let signals = v.get("signals").and_then(|s| s.as_object()).ok_or("no \"signals\" object")?;
    let mut data = [0u8; 8];
    for (sig_name, value) in signals {
        let sig = spec.signal(sig_name).ok_or_else(|| format!("{name} has no signal {sig_name:?}"))?;
        match value {
            serde_json::Value::String(choice) => {
                let raw = sig
                    .choices
                    .iter()
                    .find(|(_, n)| n == choice)
                    .map(|(r, _)| *r)
                    .ok_or_else(|| format!("{name}.{sig_name}: no value {choice:?} in its value table"))?;
                sig.set_raw_checked(&mut data, raw).map_err(|e| e.to_string())?;
            }
            serde_json::Value::Number(n) => {
                let x = n.as_f64().ok_or_else(|| format!("{name}.{sig_name}: not a number"))?;
                sig.set_physical(&mut data, x).map_err(|e| e.to_string())?;
            }
            other => return Err(format!("{name}.{sig_name}: {other} is neither a number nor a value name")),
        }
    }
    Ok((spec.id, data))
}

fn encode() -> ExitCode {
    let stdout = io::stdout();
    let mut out = BufWriter::new(stdout.lock());
    let mut bad = 0u64;
    for (n, line) in io::stdin().lock().lines().enumerate() {
        let Ok(line) = line else {
            bad += 1;
            let _ = writeln!(out, "line {}: not UTF-8", n + 1);
            continue;
        };
        if line.trim().is_empty() {
            continue;
        }
        let result =
            serde_json::from_str::<serde_json::Value>(&line).map_err(|e| e.to_string()).and_then(|v| encode_one(&v));
        match result {
            Ok((id, data)) => {
                let _ = writeln!(out, "{}", candump::format_line(0, "vcan0", id as u32, false, &data));
            }
            Err(e) => {
                bad += 1;
                let _ = writeln!(out, "line {}: {e}", n + 1);
            }
        }
    }
    let _ = out.flush();
    if bad > 0 {
        eprintln!("hev encode: {bad} line(s) not encoded");
    }
    ExitCode::SUCCESS
}

#[allow(clippy::too_many_arguments)]
fn plant(
    scenario: &str,
    can: &str,
    lockstep: bool,
    drive: bool,
    log: Option<PathBuf>,
    csv: Option<PathBuf>,
    vehicle: Option<PathBuf>,
    sets: &[String],
) -> ExitCode {
    let params = match hev_plant::load::load_vehicle(vehicle.as_deref(), sets) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("hev plant: {e}");
            return ExitCode::from(2);
        }
    };
    let sc = match Scenario::load(scenario) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("hev plant: {e}");
            return ExitCode::from(2);
        }
    };
    let mut trace = match log.as_ref().map(File::create).transpose() {
        Ok(f) => f.map(BufWriter::new),
        Err(e) => {
            eprintln!("hev plant: trace: {e}");
            return ExitCode::FAILURE;
        }
    };
    use hev_rig::plant_host::{PlantHostOptions, Timing, run};
    let r = run(PlantHostOptions {
        iface: can,
        scenario: &sc,
        drive,
        timing: if lockstep { Timing::Lockstep } else { Timing::RealTime },
        params: &params,
        log: trace.as_mut().map(|w| w as &mut dyn Write),
        ack_timeout: std::time::Duration::from_millis(200),
    });
    let r = match r {
        Ok(r) => r,
        Err(e) => {
            eprintln!("hev plant: {e}");
            return ExitCode::FAILURE;
        }
    };
    if let Some(w) = trace.as_mut()
        && let Err(e) = w.flush()
    {
        eprintln!("hev plant: trace: {e}");
        return ExitCode::FAILURE;
    }
    if let Some(path) = csv
        && let Err(e) = File::create(&path).and_then(|f| write_csv(BufWriter::new(f), &r.result.samples))
    {
        eprintln!("hev plant: {}: {e}", path.display());
        return ExitCode::FAILURE;
    }
    let modes: Vec<&str> = r.modes.iter().map(String::as_str).collect();
    println!("{SUMMARY_HEADER}");
    println!("{}", summary_line(&sc.name, &r.result, &modes));
    let speed = sc.duration_s / r.wall_s;
    if lockstep {
        println!(
            "lockstep on {can}: {speed:.1}x real time, {} frames out, {} in, {} ticks unanswered, sync round trip p50 {} us p99 {} us max {} us",
            r.frames_sent, r.frames_received, r.ack_timeouts, r.round_trip_us.0, r.round_trip_us.1, r.round_trip_us.2
        );
    } else {
        println!(
            "real time on {can}: {} frames out, {} in, tick lateness p50 {} us p99 {} us max {} us, {} deadline misses",
            r.frames_sent, r.frames_received, r.lateness_us.0, r.lateness_us.1, r.lateness_us.2, r.deadline_misses
        );
    }
    ExitCode::SUCCESS
}

fn report(out: &std::path::Path, vehicle: Option<PathBuf>, sets: &[String]) -> ExitCode {
    let params = match hev_plant::load::load_vehicle(vehicle.as_deref(), sets) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("hev report: {e}");
            return ExitCode::from(2);
        }
    };
    let bar = indicatif::ProgressBar::new(6);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed:>4} [{bar:30}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let r = hev_rig::report::write(out, &params, |what| {
        bar.set_message(what.to_string());
        bar.inc(1);
    });
    bar.finish_and_clear();
    let r = match r {
        Ok(r) => r,
        Err(e) => {
            eprintln!("hev report: {e}");
            return ExitCode::FAILURE;
        }
    };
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
    for ((n, pg, pk), (_, g, k)) in hev_rig::report::PAPER_TABLE2.iter().zip(&r.table2) {
        println!("  {n:<14} {pg:>9.1} / {g:<9.1} {pk:>8.2} / {k:.2}");
    }
    for c in &r.checks {
        println!("  check: {} -> {} (error {})", c.name, c.simulated, c.error);
    }
    ExitCode::SUCCESS
}

fn console(can: Option<String>, record_inputs: Option<PathBuf>, initial_soc_pct: f64) -> ExitCode {
    use hev_rig::console::{self, Console, InProcessBus, SocketBus};
    let rec = match record_inputs.as_ref().map(File::create).transpose() {
        Ok(f) => f,
        Err(e) => {
            eprintln!("hev console: --record-inputs: {e}");
            return ExitCode::from(2);
        }
    };
    if !(0.0..=100.0).contains(&initial_soc_pct) {
        eprintln!("hev console: --initial-soc-pct must be in [0, 100]");
        return ExitCode::from(2);
    }
    let r = match can {
        Some(iface) => match SocketBus::open(&iface) {
            Ok(bus) => console::run(Console::new(bus, rec)),
            Err(e) => Err(e),
        },
        None => match InProcessBus::new(&VehicleParams::paper(), initial_soc_pct) {
            Ok(bus) => console::run(Console::new(bus, rec)),
            Err(e) => Err(e),
        },
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hev console: {e}");
            ExitCode::FAILURE
        }
    }
}
