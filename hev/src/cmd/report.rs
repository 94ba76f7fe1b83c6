//! `hev report`: the paper's figures, Table 2, the checks and the cycles,
//! or a recorded trace decoded and plotted.
use std::path::{Path, PathBuf};

use crate::args::VehicleArgs;
use crate::error::CliError;

/// The paper's Figs. 7-9 and Table 2 from closed-loop runs, with the checks.
///
/// Writes report.html, report.md, PNG plots and CSVs: the paper's runs, Fig.
/// 8 at ξ = 2 and 2.5, Table 2 raw and corrected, the analytical checks, the
/// drive cycles, the paper's contradictions. With --results, rendered from
/// what `hev run all` and `hev cycles` recorded, without simulating; else
/// it runs them first (into OUT/results). With --from, a recorded trace
/// instead.
#[derive(clap::Args)]
pub struct Args {
    /// Folder.
    #[arg(long, default_value = "out/report")]
    out: PathBuf,
    /// A recorded candump trace (hev run --log, hev plant --log, candump
    /// -L on vcan0 or can0) to decode and plot instead of the paper's
    /// runs: trace.png, trace.md and traffic.csv (per message: count,
    /// rate, period, jitter, longest gap, E2E failures).
    #[arg(long, conflicts_with = "results")]
    from: Option<PathBuf>,
    /// Renders the records in DIR without simulating: DIR/runs.json (`hev
    /// run all --out DIR`) and DIR/cycles/cycles.json (`hev cycles --out
    /// DIR/cycles`), with their vehicle.
    #[arg(long, value_name = "DIR")]
    results: Option<PathBuf>,
    #[command(flatten)]
    vehicle: VehicleArgs,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    if let Some(trace) = a.from {
        return report_trace(&trace, &a.out);
    }
    let results = match a.results {
        Some(dir) => {
            if a.vehicle.vehicle.is_some() || !a.vehicle.sets.is_empty() || a.vehicle.ring_sun_ratio.is_some() {
                return Err(CliError::Usage(
                    "--results renders the records with the vehicle they ran; --vehicle, --set and --ring-sun-ratio do not apply"
                        .into(),
                ));
            }
            dir
        }
        None => {
            // the same runs as `hev run all` and `hev cycles`, recorded
            let params = a.vehicle.load()?;
            let dir = a.out.join("results");
            let series = crate::args::SeriesArgs::default();
            crate::cmd::run::closed_loop_runs("all", &dir, None, false, &params, &series, None)?;
            let cycles = hev_report::cycles::CYCLES.map(String::from);
            crate::cmd::cycles::run_cycles(
                &cycles,
                hev_sim::scenario::CYCLE_INITIAL_SOC_PCT,
                None,
                &dir.join("cycles"),
                &params,
                &series,
            )?;
            dir
        }
    };
    report(&a.out, &results)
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

fn report(out: &Path, results: &Path) -> Result<(), CliError> {
    let bar = indicatif::ProgressBar::new(4);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed:>4} [{bar:30}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let r = hev_report::write(out, results, |what| {
        bar.set_message(what.to_string());
        bar.inc(1);
    });
    bar.finish_and_clear();
    let r = r?;
    println!("report: {} (from {})", r.dir.join("report.html").display(), results.display());
    for name in hev_sim::results::PAPER_RUNS {
        let Some(s) = r.paper.run(name).map(|x| x.summary) else { continue };
        println!(
            "  {name:<13} engine {:>5.0} rpm  MG {:>5.0} rpm  vehicle {:>5.1} km/h  SOC {:.1} -> {:.1} %",
            s.settled_engine_speed_rpm,
            s.settled_mg_speed_rpm,
            s.final_vehicle_speed_kph,
            s.soc_start_pct,
            s.soc_end_pct
        );
    }
    if let Some((xi2, xi25)) = r.paper.fig8_mg_rpm() {
        println!("  Fig. 8 MG speed: {xi2:.0} rpm with xi = 2, {xi25:.0} rpm with xi = 2.5 (paper: 3850)");
    }
    println!("  Table 2 (* corrected for the battery)");
    for line in r.table2.text().lines() {
        println!("  {line}");
    }
    for c in &r.paper.checks {
        println!("  check: {} -> {} (error {}) {}", c.name, c.simulated, c.error, c.verdict.name());
    }
    Ok(())
}
