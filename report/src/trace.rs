//! `hev report --from TRACE`: a recorded candump trace (a bench run on
//! vcan0 or can0, `hev run --log`, candump -L) decoded with the DBC and
//! plotted as the runs are, with the bus's figures: per message its count,
//! rate, period and jitter, E2E failures, and what could not be decoded.
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use hev_sim::candump;
use hev_sim::trace::{Timing, TraceDecoder, Value};
use plotters::prelude::*;

use crate::{Curve, ReportError, mode_strip, panel, write_file};

/// One message's traffic in the trace.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Traffic {
    /// Its name in the DBC.
    pub name: String,
    /// Frames seen.
    pub count: u64,
    /// Frames per second over the trace.
    pub rate_hz: f64,
    /// Mean period between frames, ms.
    pub mean_period_ms: f64,
    /// Standard deviation of the period, ms.
    pub jitter_ms: f64,
    /// Longest gap, ms.
    pub max_gap_ms: f64,
    /// Its DBC cycle time, ms (0: not cyclic).
    pub cycle_time_ms: u32,
    /// Frames whose E2E counter or CRC failed.
    pub e2e_failures: u64,
}

/// What a trace gave.
#[derive(Clone, Debug, Default)]
pub struct TraceReport {
    /// The folder written.
    pub dir: PathBuf,
    /// First to last frame, s.
    pub duration_s: f64,
    /// Per CAN ID.
    pub traffic: BTreeMap<u32, Traffic>,
    /// Lines that were not candump frames, frames with unknown IDs or
    /// wrong lengths, extended frames: (line number, why), the first 20.
    pub not_decoded: Vec<(usize, String)>,
    /// How many there were in all.
    pub not_decoded_count: u64,
}

/// Decodes `trace` and writes `dir/trace.png`, `dir/trace.md` and
/// `dir/traffic.csv`.
pub fn write(trace: &Path, dir: &Path) -> Result<TraceReport, ReportError> {
    crate::register_font()?;
    let text =
        std::fs::read_to_string(trace).map_err(|source| ReportError::Io { path: trace.to_path_buf(), source })?;
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Io { path: dir.to_path_buf(), source })?;
    let mut series: BTreeMap<(&'static str, &'static str), Vec<(f64, f64)>> = BTreeMap::new();
    let mut modes: Vec<(f64, &'static str)> = Vec::new();
    let mut times: BTreeMap<u32, Vec<f64>> = BTreeMap::new();
    let mut decoder = TraceDecoder::new();
    let mut report = TraceReport { dir: dir.to_path_buf(), ..TraceReport::default() };
    let mut t0 = None;
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let mut refuse = |why: String| {
            report.not_decoded_count += 1;
            if report.not_decoded.len() < 20 {
                report.not_decoded.push((i + 1, why));
            }
        };
        let f = match candump::parse_line(line) {
            Ok(f) => f,
            Err(e) => {
                refuse(e.to_string());
                continue;
            }
        };
        let d = match decoder.decode(f.id, f.extended, &f.data) {
            Ok(d) => d,
            Err(e) => {
                refuse(e.to_string());
                continue;
            }
        };
        let t = (f.time_us - *t0.get_or_insert(f.time_us)) as f64 / 1e6;
        let spec = d.spec();
        times.entry(f.id).or_default().push(t);
        let tr = report.traffic.entry(f.id).or_default();
        tr.name = spec.name.to_string();
        tr.cycle_time_ms = spec.cycle_time_ms as u32;
        if d.e2e_failed() {
            tr.e2e_failures += 1;
        }
        for (s, v) in d.signals() {
            if spec.name == "ECU_ActuatorCommand" && s.name == "CmdActiveMode" {
                modes.push((t, if let Value::Choice(m) = v { m } else { "?" }));
            }
            series.entry((spec.name, s.name)).or_default().push((t, s.get_physical(d.msg.as_bytes())));
        }
        report.duration_s = t;
    }
    for (id, ts) in &times {
        let tr = report.traffic.get_mut(id).expect("every timed ID has its traffic");
        tr.count = ts.len() as u64;
        tr.rate_hz = if report.duration_s > 0.0 { tr.count as f64 / report.duration_s } else { 0.0 };
        let timing = Timing::of(ts);
        (tr.mean_period_ms, tr.jitter_ms, tr.max_gap_ms) = (timing.mean_period_ms, timing.jitter_ms, timing.max_gap_ms);
    }
    if report.traffic.is_empty() {
        return Err(ReportError::Plot(format!(
            "{}: no frame of the DBC in it ({} line(s) not decoded)",
            trace.display(),
            report.not_decoded_count
        )));
    }
    plot(&dir.join("trace.png"), trace, &report, &series, &modes)?;
    write_file(dir.join("traffic.csv"), traffic_csv(&report))?;
    write_file(dir.join("trace.md"), markdown(trace, &report))?;
    Ok(report)
}

fn plot(
    path: &Path,
    trace: &Path,
    r: &TraceReport,
    series: &BTreeMap<(&'static str, &'static str), Vec<(f64, f64)>>,
    modes: &[(f64, &'static str)],
) -> Result<(), ReportError> {
    let t_end = r.duration_s.max(0.01);
    let get = |m: &'static str, s: &'static str| series.get(&(m, s)).cloned().unwrap_or_default();
    let root = BitMapBackend::new(path, (1100, 1290)).into_drawing_area();
    root.fill(&WHITE).map_err(ReportError::plot)?;
    let (head, body) = root.split_vertically(40);
    let title = format!("{}: decoded with dbc/hev.dbc", trace.display());
    head.draw(&Text::new(title, (10, 10), ("sans-serif", 20).into_font())).map_err(ReportError::plot)?;
    let (body, strip) = body.split_vertically(1160);
    let rows = body.split_evenly((4, 1));
    let speeds: [Curve<'_>; 3] = [
        ("engine", RGBColor(31, 119, 180), get("PLANT_Engine", "EngineSpeed")),
        ("MG (sun)", RGBColor(214, 39, 40), get("PLANT_MotorGenerator", "MgSpeed")),
        ("carrier", RGBColor(127, 127, 127), get("PLANT_Psd", "CarrierSpeed")),
    ];
    panel(
        &rows[0],
        "Engine, MG and carrier speed (PLANT_Engine, PLANT_MotorGenerator, PLANT_Psd)",
        "speed (rpm)",
        t_end,
        &speeds,
        &[],
    )?;
    panel(
        &rows[1],
        "Vehicle speed (PLANT_Vehicle)",
        "speed (km/h)",
        t_end,
        &[("vehicle", RGBColor(44, 160, 44), get("PLANT_Vehicle", "VehicleSpeed"))],
        &[],
    )?;
    panel(
        &rows[2],
        "SOC and battery current (PLANT_Battery)",
        "SOC (%), current (A)",
        t_end,
        &[
            ("SOC", RGBColor(148, 103, 189), get("PLANT_Battery", "BatterySoc")),
            ("current (discharging +)", RGBColor(140, 86, 75), get("PLANT_Battery", "BatteryCurrent")),
        ],
        &[],
    )?;
    panel(
        &rows[3],
        "Driver's pedals (DRIVER_Command)",
        "pedal (%)",
        t_end,
        &[
            ("throttle", RGBColor(31, 119, 180), get("DRIVER_Command", "ThrottlePedal")),
            ("brake", RGBColor(214, 39, 40), get("DRIVER_Command", "BrakePedal")),
        ],
        &[],
    )?;
    // the mode strip wants one mode per equal slice of time: resample at 10 ms
    let n = (t_end / 0.01).ceil() as usize + 1;
    let mut k = 0;
    let names: Vec<&str> = (0..n)
        .map(|i| {
            let t = i as f64 * 0.01;
            while k + 1 < modes.len() && modes[k + 1].0 <= t {
                k += 1;
            }
            modes.get(k).map_or("-", |m| m.1)
        })
        .collect();
    mode_strip(&strip, &names, t_end)?;
    root.present().map_err(|x| ReportError::Plot(format!("{}: {x}", path.display())))
}

fn traffic_csv(r: &TraceReport) -> String {
    let mut s = String::from("id,name,count,rate_hz,mean_period_ms,jitter_ms,max_gap_ms,dbc_cycle_ms,e2e_failures\n");
    for (id, t) in &r.traffic {
        let _ = writeln!(
            s,
            "0x{id:03X},{},{},{:.2},{:.3},{:.3},{:.3},{},{}",
            t.name, t.count, t.rate_hz, t.mean_period_ms, t.jitter_ms, t.max_gap_ms, t.cycle_time_ms, t.e2e_failures
        );
    }
    s
}

fn markdown(trace: &Path, r: &TraceReport) -> String {
    let mut s = format!(
        "# {}\n\n{:.3} s, {} frames of the DBC, {} line(s) not decoded.\n\n![trace](trace.png)\n\n| ID | message | frames | rate | period | jitter (σ) | longest gap | DBC cycle | E2E failures |\n|---|---|---|---|---|---|---|---|---|\n",
        trace.display(),
        r.duration_s,
        r.traffic.values().map(|t| t.count).sum::<u64>(),
        r.not_decoded_count
    );
    for (id, t) in &r.traffic {
        let _ = writeln!(
            s,
            "| 0x{id:03X} | {} | {} | {:.1} Hz | {:.2} ms | {:.3} ms | {:.1} ms | {} | {} |",
            t.name,
            t.count,
            t.rate_hz,
            t.mean_period_ms,
            t.jitter_ms,
            t.max_gap_ms,
            if t.cycle_time_ms > 0 { format!("{} ms", t.cycle_time_ms) } else { "-".into() },
            t.e2e_failures
        );
    }
    for (n, why) in &r.not_decoded {
        let _ = writeln!(s, "\nline {n}: {why}");
    }
    s
}
