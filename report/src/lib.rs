//! `hev report`: the paper's Figs. 7-9 and Table 2 produced by the rig,
//! beside the paper's numbers, with the analytical checks. A folder that
//! opens with no network: report.html, report.md, PNG plots, the CSVs.
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};

use hev_plant::runs::Summary;
use hev_sim::results::{CYCLES_FILE, Check, CycleResults, PaperResults, RUNS_FILE, ResultsError, Series, Table2Row};
use plotters::prelude::*;

pub mod cycles;
pub mod trace;

pub use hev_sim::results::PAPER_TABLE2;

/// What the paper says its figures show.
pub const PAPER_FIGURES: [(&str, &str); 3] = [
    ("engine-drive", "Fig. 7: engine 800 → ≈1500 rpm while the vehicle accelerates to its final speed"),
    ("recharge", "Fig. 8: engine 800 → ≈1100 rpm, MG ≈ 3850 rpm, SOC rising from 50 %"),
    ("synergy", "Fig. 9: engine ≈1500 rpm, MG speed negative, vehicle accelerating"),
];

const CONTRADICTIONS: &str = include_str!("../../docs/contradictions.md");

/// What `write` rendered.
pub struct Report {
    /// The folder.
    pub dir: PathBuf,
    /// The paper's runs, as recorded.
    pub paper: PaperResults,
    /// The cycles, as recorded.
    pub cycles: CycleResults,
    /// Table 2.
    pub table2: Table,
    /// The checks.
    pub checks: Table,
}

/// What stopped the report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// No usable font for the plots.
    #[error("{0}")]
    Font(String),
    /// A plot could not be drawn or written.
    #[error("plot: {0}")]
    Plot(String),
    /// A file of the report could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A record could not be read.
    #[error(transparent)]
    Results(#[from] ResultsError),
}

impl ReportError {
    fn plot(e: impl std::fmt::Display) -> Self {
        ReportError::Plot(e.to_string())
    }
}

/// Writes one file of the report, naming it in the error.
fn write_file(path: PathBuf, contents: impl AsRef<[u8]>) -> Result<(), ReportError> {
    fs::write(&path, contents).map_err(|source| ReportError::Io { path, source })
}

/// Registers DejaVu Sans (Debian's fonts-dejavu-core) for the plots.
fn register_font() -> Result<(), ReportError> {
    let candidates = [
        std::env::var("HEV_FONT").unwrap_or_default(),
        "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf".into(),
        "/usr/share/fonts/TTF/DejaVuSans.ttf".into(),
    ];
    for c in candidates.iter().filter(|c| !c.is_empty()) {
        if let Ok(bytes) = fs::read(c) {
            let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            return plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
                .map_err(|_| ReportError::Font(format!("{c}: not a usable TrueType font")));
        }
    }
    Err(ReportError::Font("no font for the plots: install fonts-dejavu-core or set HEV_FONT to a .ttf file".into()))
}

fn mode_colour(m: &str) -> RGBColor {
    match m {
        "CHARGING" => RGBColor(44, 160, 44),
        "ICE_ONLY" => RGBColor(31, 119, 180),
        "SYNERGY" => RGBColor(255, 127, 14),
        "MANUAL" => RGBColor(148, 103, 189),
        "SAFE" => RGBColor(214, 39, 40),
        "ENGINE_STOP" => RGBColor(23, 190, 207),
        _ => RGBColor(160, 160, 160),
    }
}

type Curve<'a> = (&'a str, RGBColor, Vec<(f64, f64)>);

/// A horizontal reference line: the value and what it is (a paper figure).
type Reference<'a> = (f64, &'a str);

/// A tick label with as many decimals as the tick step needs, and never "-0".
fn tick_text(v: f64, step: f64) -> String {
    let decimals = if step >= 0.999 {
        0
    } else if step >= 0.0999 {
        1
    } else {
        2
    };
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-').chars().all(|c| c == '0' || c == '.') {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// The corner of the plot where the legend covers the fewest points.
fn legend_corner(series: &[Curve<'_>], x: (f64, f64), y: (f64, f64)) -> SeriesLabelPosition {
    let corners = [
        (SeriesLabelPosition::UpperRight, true, true),
        (SeriesLabelPosition::UpperLeft, false, true),
        (SeriesLabelPosition::LowerRight, true, false),
        (SeriesLabelPosition::LowerLeft, false, false),
    ];
    let covered = |right: bool, upper: bool| {
        series
            .iter()
            .flat_map(|(_, _, p)| p.iter())
            .filter(|(px, py)| {
                let fx = (px - x.0) / (x.1 - x.0);
                let fy = (py - y.0) / (y.1 - y.0);
                (if right { fx > 0.75 } else { fx < 0.25 }) && (if upper { fy > 0.6 } else { fy < 0.4 })
            })
            .count()
    };
    corners.into_iter().min_by_key(|(_, r, u)| covered(*r, *u)).map_or(SeriesLabelPosition::UpperRight, |c| c.0)
}

fn panel(
    area: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    title: &str,
    y_label: &str,
    t_end: f64,
    series: &[Curve<'_>],
    refs: &[Reference<'_>],
) -> Result<(), ReportError> {
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    for (_, _, pts) in series {
        for &(_, y) in pts {
            lo = lo.min(y);
            hi = hi.max(y);
        }
    }
    for (v, _) in refs {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    if !(lo.is_finite() && hi.is_finite()) || lo > hi {
        lo = 0.0;
        hi = 1.0;
    }
    let mut caption = title.to_string();
    if hi - lo < 1e-9 * hi.abs().max(1.0) {
        // a flat series (a band never applied): say so, on a readable span
        caption = format!("{title}: {} throughout", tick_text(hi, 1.0));
        let half = (0.1 * hi.abs()).max(1.0);
        lo -= half;
        hi += half;
    }
    let pad = (hi - lo) * 0.08;
    let (y0, y1) = (lo - pad, hi + pad);
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(66)
        .build_cartesian_2d(0.0..t_end, y0..y1)
        .map_err(ReportError::plot)?;
    let (x_step, y_step) = (t_end / 10.0, (y1 - y0) / 10.0);
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc(y_label)
        .x_label_formatter(&|x| tick_text(*x, x_step))
        .y_label_formatter(&|y| tick_text(*y, y_step))
        .label_style(("sans-serif", 13))
        .draw()
        .map_err(ReportError::plot)?;
    // Earlier series are drawn wider, so a later one on top of the same
    // values (two bands both released) leaves the earlier one's edges seen.
    let n = series.len();
    for (k, (name, colour, pts)) in series.iter().enumerate() {
        let (c, w) = (*colour, 2 + (n - 1 - k) as u32);
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(w)))
            .map_err(ReportError::plot)?
            .label(*name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(w)));
    }
    for (v, what) in refs {
        let v = *v;
        chart
            .draw_series(DashedLineSeries::new(vec![(0.0, v), (t_end, v)], 8, 6, BLACK.stroke_width(1)))
            .map_err(ReportError::plot)?
            .label(format!("{what}: {}", tick_text(v, 1.0)))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.stroke_width(1)));
    }
    chart
        .configure_series_labels()
        .position(legend_corner(series, (0.0, t_end), (y0, y1)))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 13))
        .draw()
        .map_err(ReportError::plot)?;
    Ok(())
}

/// Plots one run: speeds (Figs. 7-9), vehicle speed, SOC, battery current,
/// band forces, and the ECU's mode as a band along the time axis.
pub fn plot_run(path: &Path, title: &str, r: &Series, paper: &[Reference<'_>]) -> Result<(), ReportError> {
    let s = &r.samples;
    let t_end = s.last().map(|x| x.time_s).unwrap_or(1.0).max(0.01);
    let col = |f: fn(&hev_plant::Sample) -> f64| s.iter().map(|x| (x.time_s, f(x))).collect::<Vec<_>>();
    let root = BitMapBackend::new(path, (1100, 1530)).into_drawing_area();
    root.fill(&WHITE).map_err(ReportError::plot)?;
    let (head, body) = root.split_vertically(40);
    head.draw(&Text::new(title.to_string(), (10, 10), ("sans-serif", 22).into_font())).map_err(ReportError::plot)?;
    let (body, strip) = body.split_vertically(1400);
    let rows = body.split_evenly((5, 1));
    panel(
        &rows[0],
        "Engine, MG and carrier speed",
        "speed (rpm)",
        t_end,
        &[
            ("engine", RGBColor(31, 119, 180), col(|x| x.engine_speed_rpm)),
            ("MG (sun)", RGBColor(214, 39, 40), col(|x| x.mg_speed_rpm)),
            ("carrier", RGBColor(127, 127, 127), col(|x| x.carrier_speed_rpm)),
        ],
        paper,
    )?;
    panel(
        &rows[1],
        "Vehicle speed",
        "speed (km/h)",
        t_end,
        &[("vehicle", RGBColor(44, 160, 44), col(|x| x.vehicle_speed_kph))],
        &[],
    )?;
    panel(&rows[2], "State of charge", "SOC (%)", t_end, &[("SOC", RGBColor(148, 103, 189), col(|x| x.soc_pct))], &[])?;
    panel(
        &rows[3],
        "Battery current (positive: discharging)",
        "current (A)",
        t_end,
        &[("battery", RGBColor(140, 86, 75), col(|x| x.battery_current_a))],
        &[],
    )?;
    panel(
        &rows[4],
        "Brake band forces (applied)",
        "force (N)",
        t_end,
        &[
            ("sun band BB2", RGBColor(23, 190, 207), col(|x| x.sun_band_force_n)),
            ("ring band BB1", RGBColor(188, 189, 34), col(|x| x.ring_band_force_n)),
        ],
        &[],
    )?;
    let names: Vec<&str> = r.modes.iter().map(|m| m.name()).collect();
    mode_strip(&strip, &names, t_end)?;
    root.present().map_err(|x| ReportError::Plot(format!("{}: {x}", path.display())))
}

/// The ECU's mode as a band along the time axis (under panels whose plot
/// area starts 78 px in and ends 12 px before the edge), each stretch in its
/// mode's colour and named where it is wide enough; the time axis under
/// it, and a key of every mode it shows (the narrow ones included).
fn mode_strip(
    strip: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    modes: &[&str],
    t_end: f64,
) -> Result<(), ReportError> {
    let (w, _) = strip.dim_in_pixel();
    let x0 = 78.0;
    let span = w as f64 - x0 - 12.0;
    let n = modes.len().max(1);
    let mut start = 0;
    let mut seen: Vec<&str> = Vec::new();
    let font = |size| ("sans-serif", size).into_font();
    for i in 1..=n {
        if i == n || modes[i] != modes[start] {
            let name = modes[start];
            if !seen.contains(&name) {
                seen.push(name);
            }
            let (a, b) = (x0 + span * start as f64 / n as f64, x0 + span * i as f64 / n as f64);
            strip
                .draw(&Rectangle::new([(a as i32, 6), (b.ceil() as i32, 30)], mode_colour(name).filled()))
                .map_err(ReportError::plot)?;
            if b - a > 90.0 {
                strip
                    .draw(&Text::new(name.to_string(), (a as i32 + 4, 12), font(14).color(&WHITE)))
                    .map_err(ReportError::plot)?;
            }
            start = i;
        }
    }
    strip.draw(&Text::new("ECU mode", (4, 12), font(14))).map_err(ReportError::plot)?;
    // the time axis: steps of 1, 2 or 5 × 10^k, at most ten
    let raw = t_end / 10.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    let mut t = 0.0;
    while t <= t_end + 1e-9 {
        let x = (x0 + span * t / t_end) as i32;
        strip.draw(&PathElement::new(vec![(x, 30), (x, 35)], BLACK)).map_err(ReportError::plot)?;
        strip.draw(&Text::new(tick_text(t, step), (x - 8, 37), font(12))).map_err(ReportError::plot)?;
        t += step;
    }
    strip.draw(&Text::new("time (s)", ((x0 + span / 2.0) as i32 - 20, 52), font(12))).map_err(ReportError::plot)?;
    let mut x = x0 as i32;
    for name in seen {
        strip.draw(&Rectangle::new([(x, 70), (x + 14, 82)], mode_colour(name).filled())).map_err(ReportError::plot)?;
        strip.draw(&Text::new(name.to_string(), (x + 18, 70), font(13))).map_err(ReportError::plot)?;
        x += 30 + 9 * name.len() as i32;
    }
    Ok(())
}

/// A table computed once and rendered as CSV, Markdown, HTML and text:
/// the same cells in each.
pub struct Table {
    /// The columns.
    pub columns: Vec<Column>,
    /// The rows.
    pub rows: Vec<Row>,
}

/// A column of a [`Table`].
pub struct Column {
    /// Its heading on a page.
    pub title: &'static str,
    /// Its CSV header.
    pub key: &'static str,
    /// Where a page's cells carry an id, its last part (`PREFIX-ROW-ID`).
    pub id: Option<&'static str>,
}

/// A row of a [`Table`].
pub struct Row {
    /// Its key in the page's ids.
    pub key: String,
    /// One text per column.
    pub cells: Vec<String>,
}

impl Table {
    /// RFC 4180: a cell with a comma, a quote or a line break quoted.
    pub fn csv(&self) -> String {
        let cell = |c: &str| {
            if c.contains([',', '"', '\n']) { format!("\"{}\"", c.replace('"', "\"\"")) } else { c.to_string() }
        };
        let mut s = self.columns.iter().map(|c| c.key).collect::<Vec<_>>().join(",");
        s.push('\n');
        for r in &self.rows {
            s.push_str(&r.cells.iter().map(|c| cell(c)).collect::<Vec<_>>().join(","));
            s.push('\n');
        }
        s
    }

    /// A Markdown table.
    pub fn markdown(&self) -> String {
        let mut s = format!("| {} |\n", self.columns.iter().map(|c| c.title).collect::<Vec<_>>().join(" | "));
        let _ = writeln!(s, "|{}", "---|".repeat(self.columns.len()));
        for r in &self.rows {
            let _ =
                writeln!(s, "| {} |", r.cells.iter().map(|c| c.replace('|', "\\|")).collect::<Vec<_>>().join(" | "));
        }
        s
    }

    /// An HTML table with id `prefix`; the cells of a column with an id are
    /// `PREFIX-ROW-ID`, for a test (or a script) to read them.
    pub fn html(&self, prefix: &str) -> String {
        let mut s = format!("<table id=\"{prefix}\"><tr>");
        for c in &self.columns {
            let _ = write!(s, "<th>{}</th>", esc(c.title));
        }
        s.push_str("</tr>");
        for r in &self.rows {
            s.push_str("<tr>");
            for (c, x) in self.columns.iter().zip(&r.cells) {
                match c.id {
                    Some(id) => {
                        let _ = write!(s, "<td id=\"{prefix}-{}-{id}\">{}</td>", esc(&r.key), esc(x));
                    }
                    None => {
                        let _ = write!(s, "<td>{}</td>", esc(x));
                    }
                }
            }
            s.push_str("</tr>");
        }
        s.push_str("</table>");
        s
    }

    /// Columns aligned for a terminal.
    pub fn text(&self) -> String {
        let width = |i: usize| {
            self.rows.iter().map(|r| r.cells[i].chars().count()).chain([self.columns[i].title.chars().count()]).max()
        };
        let widths: Vec<usize> = (0..self.columns.len()).map(|i| width(i).unwrap_or(0)).collect();
        let line = |cells: Vec<&str>| {
            let parts: Vec<String> = cells.iter().zip(&widths).map(|(c, w)| format!("{c:<w$}")).collect();
            parts.join("  ").trim_end().to_string() + "\n"
        };
        let mut s = line(self.columns.iter().map(|c| c.title).collect());
        for r in &self.rows {
            s.push_str(&line(r.cells.iter().map(String::as_str).collect()));
        }
        s
    }
}

fn opt(v: Option<f64>, p: usize) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.p$}"))
}

/// Table 2: the paper's figures beside the rig's, raw and corrected.
pub fn table2(rows: &[Table2Row]) -> Table {
    let col = |title, key, id| Column { title, key, id };
    Table {
        columns: vec![
            col("run", "run", None),
            col("g/kWh, paper", "paper_g_per_kwh", None),
            col("g/kWh, rig", "rig_g_per_kwh", Some("g_per_kwh")),
            col("g/kWh*, rig", "rig_corrected_g_per_kwh", Some("corrected_g_per_kwh")),
            col("km/L, paper", "paper_km_per_l", None),
            col("km/L, rig", "rig_km_per_l", Some("km_per_l")),
            col("km/L*, rig", "rig_corrected_km_per_l", Some("corrected_km_per_l")),
            col("battery net, kJ", "battery_net_kj", None),
        ],
        rows: rows
            .iter()
            .map(|r| Row {
                key: r.run.to_string(),
                cells: vec![
                    r.run.to_string(),
                    r.paper_g_per_kwh.to_string(),
                    opt(r.g_per_kwh, 1),
                    opt(r.corrected_g_per_kwh, 1),
                    r.paper_km_per_l.to_string(),
                    opt(r.km_per_l, 2),
                    opt(r.corrected_km_per_l, 2),
                    format!("{:.0}", r.battery_net_kj),
                ],
            })
            .collect(),
    }
}

/// The analytical checks; rows keyed by their index.
pub fn checks_table(checks: &[Check]) -> Table {
    let col = |title, key, id| Column { title, key, id };
    Table {
        columns: vec![
            col("check", "check", None),
            col("expected", "expected", None),
            col("simulated", "simulated", None),
            col("error", "error", None),
            col("tolerance", "tolerance", None),
            col("result", "result", Some("result")),
        ],
        rows: checks
            .iter()
            .enumerate()
            .map(|(i, c)| Row {
                key: i.to_string(),
                cells: vec![
                    c.name.clone(),
                    c.expected.clone(),
                    c.simulated.clone(),
                    c.error.clone(),
                    c.tolerance.clone(),
                    c.verdict.name().to_string(),
                ],
            })
            .collect(),
    }
}

/// The folder whose records a report renders: `hev run all`'s, with `hev
/// cycles`' in its `cycles/` (as ci/main writes them).
pub fn records(results: &Path) -> (PathBuf, PathBuf) {
    (results.join(RUNS_FILE), results.join("cycles").join(CYCLES_FILE))
}

/// Renders the report of the records in `results` ([`records`]) into
/// `dir`: simulates nothing. The runs' CSVs the page links are copied in,
/// so that the folder opens on its own.
pub fn write(dir: &Path, results: &Path, mut progress: impl FnMut(&str)) -> Result<Report, ReportError> {
    register_font()?;
    let (runs_path, cycles_path) = records(results);
    let paper = PaperResults::load(&runs_path)?;
    let cycles = CycleResults::load(&cycles_path)?;
    fs::create_dir_all(dir).map_err(|source| ReportError::Io { path: dir.to_path_buf(), source })?;
    for (name, fig) in PAPER_FIGURES {
        progress(name);
        let Some(rec) = paper.run(name) else { continue };
        let series = Series::load(results, &rec.samples_csv, &rec.modes)?;
        let csv = dir.join(format!("{name}.csv"));
        if results.join(&rec.samples_csv) != csv {
            fs::copy(results.join(&rec.samples_csv), &csv).map_err(|source| ReportError::Io { path: csv, source })?;
        }
        let mut modes = String::from("time_s,ecu_mode\n");
        for c in &rec.modes {
            let _ = writeln!(modes, "{},{}", hev_plant::runs::exact_time(c.time_s), c.mode);
        }
        write_file(dir.join(format!("{name}-modes.csv")), modes)?;
        let fig = fig.split(':').next().unwrap_or(fig);
        let how = if name == "synergy" { "Synergy requested" } else { "the ECU in AUTO" };
        let refs: &[Reference<'_>] = match name {
            "engine-drive" => &[(1500.0, "Fig. 7, engine (≈)")],
            "recharge" => &[(1100.0, "Fig. 8, engine"), (3850.0, "Fig. 8, MG")],
            "synergy" => &[(1500.0, "Fig. 9, engine (≈)")],
            _ => &[],
        };
        plot_run(&dir.join(format!("{name}.png")), &format!("{name}, closed loop with {how} ({fig})"), &series, refs)?;
    }
    let table2 = table2(&paper.table2());
    write_file(dir.join("table2.csv"), table2.csv())?;
    let checks = checks_table(&paper.checks);
    write_file(dir.join("checks.csv"), checks.csv())?;
    progress("cycles");
    cycles::write(dir, &cycles_path, &cycles, &paper.vehicle)?;
    let report = Report { dir: dir.to_path_buf(), paper, cycles, table2, checks };
    write_file(dir.join("report.md"), markdown(&report))?;
    write_file(dir.join("report.html"), html(&report))?;
    Ok(report)
}

const DEFINITIONS: &str = "Fuel consumption is the fuel mass over the energy the half shafts delivered to the driven wheels (∫ max(M_d·Ω, 0) dt), in g/kWh; mileage is the distance over the fuel volume at 745 g/L, in km/L. Both runs are 40 s from rest, 30 % throttle.";
const DIFFERENCE: &str = "Raw, Synergy looks better, as in the paper: but it takes its extra wheel energy from the battery, which the raw figures do not count. Corrected for the charge balance (the starred columns: the fuel the engine would burn to put the net battery energy back, at the run's own engine efficiency and the charge-path efficiency of steady Charging eta_chg), engine drive wins: the engine runs the same point in both modes, and a kWh that goes fuel, engine, MG, battery, MG, wheels loses more than one that goes fuel, engine, wheels. The paper's Synergy figures cannot be reached by any accounting that counts the battery: 16.65 km/L at its 1.145 g/s needs 92 km/h mean speed, and with its 313.5 g/kWh a 48 % tank-to-wheel efficiency, above the engine's own best (35 % at 236 g/kWh). Both runs are 40 s from rest, launch included.";

const FIG8_NOTE: &str = "With the ring held, eq. (7) gives MG = (1 + ξ) × carrier: 3 × 1100 = 3300 rpm with ξ = 2; Fig. 8's 3850/1100 = 3.5 means ξ = 2.5.";

/// The settled values of a run, one sentence (before its data links).
fn settled_text(x: &Summary) -> String {
    format!(
        "Settled: engine {:.0} rpm, MG {:.0} rpm, carrier {:.0} rpm; final vehicle speed {:.1} km/h; SOC {:.2} → {:.2} %.",
        x.settled_engine_speed_rpm,
        x.settled_mg_speed_rpm,
        x.settled_carrier_speed_rpm,
        x.final_vehicle_speed_kph,
        x.soc_start_pct,
        x.soc_end_pct
    )
}

fn markdown(r: &Report) -> String {
    let mut s = String::from(
        "# The paper's results, reproduced by the rig\n\nECU firmware and plant model closed loop on the in-process bus: the ECU chooses the mode itself (AUTO) in the engine-drive and recharge runs; in the synergy run the driver selects Synergy, as the paper's user does (AUTO launches in ICE only).\n\n",
    );
    for (name, fig) in PAPER_FIGURES {
        let _ = writeln!(s, "## {name}\n\n{fig}.\n\n![{name}]({name}.png)\n");
        if let Some(x) = r.paper.run(name) {
            let _ = writeln!(
                s,
                "{} Data: [{name}.csv]({name}.csv), [modes]({name}-modes.csv).\n",
                settled_text(&x.summary)
            );
        }
    }
    let fig8 = r.paper.fig8_mg_rpm().unwrap_or((f64::NAN, f64::NAN));
    let _ = writeln!(
        s,
        "### Fig. 8's MG speed\n\n| ring-to-sun ratio ξ | MG speed, rig | Fig. 8 |\n|---|---|---|\n| 2 (appendix) | {:.0} rpm | 3850 rpm |\n| 2.5 | {:.0} rpm | 3850 rpm |\n\n{FIG8_NOTE}\n",
        fig8.0, fig8.1
    );
    let _ = writeln!(s, "## Table 2\n\n{}", r.table2.markdown());
    let _ = writeln!(s, "\\* corrected for the charge balance, eta_chg = {:.3}.", r.paper.basis.charge_path_efficiency);
    let _ = writeln!(
        s,
        "\n{DEFINITIONS}\n\n{DIFFERENCE}\n\nData: [table2.csv](table2.csv).\n\n## Analytical checks\n\nRows marked identity hold by construction and validate nothing; the PASS/FAIL rows are recomputed from the logged signals and closed forms and fail on a broken vehicle (`hev audit --vehicle plant/vehicles/broken/tr3.toml`).\n\n"
    );
    let _ = writeln!(s, "{}\nData: [checks.csv](checks.csv).\n", r.checks.markdown());
    s.push_str(&cycles::markdown(&r.cycles));
    s.push_str(&CONTRADICTIONS.replacen("# ", "## ", 1));
    s
}

fn esc(x: &str) -> String {
    x.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;")
}

/// Markdown of the contradictions, as simple HTML (headings, numbered items, bold, code).
/// Markdown to HTML (CommonMark, pulldown-cmark); headings moved one level
/// down, under the report's own `<h1>`.
fn md_to_html(md: &str) -> String {
    use pulldown_cmark::{Event, HeadingLevel, Parser, Tag, TagEnd};
    let down = |l: HeadingLevel| match l {
        HeadingLevel::H1 => HeadingLevel::H2,
        HeadingLevel::H2 => HeadingLevel::H3,
        HeadingLevel::H3 => HeadingLevel::H4,
        _ => HeadingLevel::H5,
    };
    let events = Parser::new(md).map(|e| match e {
        Event::Start(Tag::Heading { level, id, classes, attrs }) => {
            Event::Start(Tag::Heading { level: down(level), id, classes, attrs })
        }
        Event::End(TagEnd::Heading(level)) => Event::End(TagEnd::Heading(down(level))),
        e => e,
    });
    let mut html = String::new();
    pulldown_cmark::html::push_html(&mut html, events);
    html
}

fn html(r: &Report) -> String {
    let mut s = String::from(
        "<!doctype html><html lang=\"en\"><head><meta charset=\"utf-8\"><title>HEV rig: the paper's results</title><style>body{font-family:sans-serif;max-width:1150px;margin:auto;padding:1em}table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #999;padding:4px 8px;text-align:left}img{max-width:100%;border:1px solid #ccc}</style></head><body>",
    );
    s.push_str("<h1>The paper's results, reproduced by the rig</h1><p>ECU firmware and plant model closed loop on the in-process bus: the ECU chooses the mode itself (AUTO) in the engine-drive and recharge runs; in the synergy run the driver selects Synergy, as the paper's user does (AUTO launches in ICE only).</p>");
    for (name, fig) in PAPER_FIGURES {
        let _ = write!(s, "<h2>{name}</h2><p>{}.</p><img src=\"{name}.png\" alt=\"{name} run\">", esc(fig));
        if let Some(x) = r.paper.run(name) {
            let _ = write!(
                s,
                "<p>{} Data: <a href=\"{name}.csv\">{name}.csv</a>, <a href=\"{name}-modes.csv\">modes</a>.</p>",
                esc(&settled_text(&x.summary))
            );
        }
    }
    let fig8 = r.paper.fig8_mg_rpm().unwrap_or((f64::NAN, f64::NAN));
    let _ = write!(
        s,
        "<h3>Fig. 8's MG speed</h3><table><tr><th>ring-to-sun ratio ξ</th><th>MG speed, rig</th><th>Fig. 8</th></tr><tr><td>2 (appendix)</td><td id=\"fig8-xi2\">{:.0} rpm</td><td>3850 rpm</td></tr><tr><td>2.5</td><td id=\"fig8-xi25\">{:.0} rpm</td><td>3850 rpm</td></tr></table><p>{}</p>",
        fig8.0,
        fig8.1,
        esc(FIG8_NOTE)
    );
    let _ = write!(s, "<h2>Table 2</h2>{}", r.table2.html("t2"));
    let _ = write!(
        s,
        "<p>* corrected for the charge balance, eta_chg = {:.3}.</p><p>{}</p><p>{}</p><p>Data: <a href=\"table2.csv\">table2.csv</a>.</p>",
        r.paper.basis.charge_path_efficiency,
        esc(DEFINITIONS),
        esc(DIFFERENCE)
    );
    s.push_str("<h2>Analytical checks</h2><p>Rows marked identity hold by construction and validate nothing; the PASS/FAIL rows are recomputed from the logged signals and closed forms and fail on a broken vehicle (hev audit --vehicle plant/vehicles/broken/tr3.toml).</p>");
    s.push_str(&r.checks.html("check"));
    s.push_str("<p>Data: <a href=\"checks.csv\">checks.csv</a>.</p>");
    s.push_str(&md_to_html(&cycles::markdown(&r.cycles).replacen("## ", "# ", 1)));
    s.push_str(&md_to_html(CONTRADICTIONS));
    // A self-check a browser runs on load: how many images decoded.
    s.push_str("<script>window.addEventListener('load',function(){var i=document.images,ok=0;for(var k=0;k<i.length;k++){if(i[k].complete&&i[k].naturalWidth>0)ok++;}document.body.setAttribute('data-images-loaded',ok+'/'+i.length);});</script></body></html>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::{Column, Row, Table, legend_corner, md_to_html, tick_text};

    #[test]
    fn a_table_renders_the_same_cells_everywhere() {
        let t = Table {
            columns: vec![
                Column { title: "run", key: "run", id: None },
                Column { title: "km/L, rig", key: "rig_km_per_l", id: Some("km_per_l") },
            ],
            rows: vec![
                Row { key: "a".into(), cells: vec!["x, \"y\"".into(), "7.32".into()] },
                Row { key: "b<".into(), cells: vec!["p|q".into(), "-".into()] },
            ],
        };
        assert_eq!(t.csv(), "run,rig_km_per_l\n\"x, \"\"y\"\"\",7.32\np|q,-\n");
        assert_eq!(t.markdown(), "| run | km/L, rig |\n|---|---|\n| x, \"y\" | 7.32 |\n| p\\|q | - |\n");
        let h = t.html("t2");
        assert!(h.contains("<td id=\"t2-a-km_per_l\">7.32</td>") && h.contains("id=\"t2-b&lt;-km_per_l\""), "{h}");
        assert_eq!(t.text(), "run     km/L, rig\nx, \"y\"  7.32\np|q     -\n");
    }
    use plotters::prelude::{RGBColor, SeriesLabelPosition};

    #[test]
    fn tick_labels_have_the_decimals_their_step_needs_and_no_minus_zero() {
        assert_eq!(tick_text(1500.0, 500.0), "1500");
        assert_eq!(tick_text(-0.0, 500.0), "0");
        assert_eq!(tick_text(-0.04, 0.5), "0.0");
        assert_eq!(tick_text(50.25, 0.2), "50.2");
        assert_eq!(tick_text(0.05, 0.05), "0.05");
        assert_eq!(tick_text(-2.5, 0.5), "-2.5");
    }

    #[test]
    fn the_legend_goes_where_the_curves_are_not() {
        // a curve rising to the upper right: the legend goes upper left
        let rising: Vec<(f64, f64)> = (0..=100).map(|k| (k as f64, k as f64)).collect();
        let s = [("x", RGBColor(0, 0, 0), rising)];
        assert!(matches!(legend_corner(&s, (0.0, 100.0), (0.0, 100.0)), SeriesLabelPosition::UpperLeft));
        // flat at the top: a lower corner
        let top: Vec<(f64, f64)> = (0..=100).map(|k| (k as f64, 95.0)).collect();
        let s = [("x", RGBColor(0, 0, 0), top)];
        assert!(matches!(
            legend_corner(&s, (0.0, 100.0), (0.0, 100.0)),
            SeriesLabelPosition::LowerRight | SeriesLabelPosition::LowerLeft
        ));
    }

    #[test]
    fn a_paragraph_over_several_lines_stays_one_paragraph() {
        let h = md_to_html("# Title\n\nOne sentence\nthat goes on.\n\n1. **bold** `code`\n   more\n2. two\n");
        assert!(h.contains("<h2>Title</h2>"), "{h}");
        assert!(h.contains("<p>One sentence\nthat goes on.</p>"), "{h}");
        assert!(h.contains("<li><strong>bold</strong> <code>code</code>\nmore</li>"), "{h}");
    }
}
