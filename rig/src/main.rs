//! `hev`: the HEV rig.
use std::fs::File;
use std::io::{self, BufRead, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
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
    },
    /// Bus load of the DBC's schedule at 500 kbit/s and 1 Mbit/s.
    Busload,
}

fn main() -> ExitCode {
    match Cli::parse().cmd {
        Cmd::Run { scenario, out, log, vehicle, sets } => run(&scenario, &out, log, vehicle, &sets),
        Cmd::Decode { file, json } => decode(file, json),
        Cmd::Encode => encode(),
        Cmd::Ecu { can, duration_s, storage } => {
            let duration = match duration_s {
                Some(d) if d.is_finite() && d > 0.0 => Some(std::time::Duration::from_secs_f64(d)),
                Some(d) => {
                    eprintln!("hev ecu: --duration-s must be a positive number, is {d}");
                    return ExitCode::from(2);
                }
                None => None,
            };
            match hev_rig::ecu_host::run(&can, &storage, duration) {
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

fn run(which: &str, out: &PathBuf, log: bool, vehicle: Option<PathBuf>, sets: &[String]) -> ExitCode {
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
    println!(
        "{:<14} {:>9} {:>9} {:>10} {:>9} {:>12} {:>9} {:>8}  modes",
        "run", "engine", "MG", "vehicle", "SOC", "fuel", "g/kWh", "km/L"
    );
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
        let r = match closed_loop::run(&sc, &params, trace.as_mut().map(|w| w as &mut dyn Write)) {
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
        let mut seq: Vec<String> = Vec::new();
        for m in &r.modes {
            let n = format!("{m:?}");
            if seq.last() != Some(&n) {
                seq.push(n);
            }
        }
        let opt = |v: Option<f64>, p: usize| v.map(|x| format!("{x:.p$}")).unwrap_or_else(|| "-".into());
        println!(
            "{:<14} {:>5.0} rpm {:>5.0} rpm {:>6.1} km/h {:>4.1}->{:<4.1} {:>8.1} g {:>9} {:>8}  {}",
            sc.name,
            s.settled_engine_speed_rpm,
            s.settled_mg_speed_rpm,
            s.final_vehicle_speed_kph,
            s.soc_start_pct,
            s.soc_end_pct,
            s.fuel_used_g,
            opt(s.fuel_consumption_g_per_kwh, 1),
            opt(s.mileage_km_per_l, 2),
            seq.join(" > ")
        );
        eprintln!(
            "  {}: {} frames, {:.0}x real time, energy residual {:.1e}, csv {}",
            sc.name,
            r.frames,
            sc.duration_s / wall,
            s.energy_residual_rel,
            csv.display()
        );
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
