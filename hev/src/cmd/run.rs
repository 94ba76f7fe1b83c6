//! `hev run`: scenarios closed loop on the in-process bus, or the paper's
//! runs open loop with Table 1's settings.
use std::io::Write;
use std::path::{Path, PathBuf};

use hev_plant::VehicleParams;
use hev_plant::runs::summarise;
use hev_sim::closed_loop;
use hev_sim::open_loop::PaperRun;
use hev_sim::results::{self, FuelBasis, PaperResults, RunRecord, Verdict};
use hev_sim::scenario::{BUILT_IN, Scenario};

use crate::args::{ClockArgs, SeriesArgs, VehicleArgs, sim_length_s};
use crate::error::{CliError, create, create_dir, write_samples};
use crate::summary::{SUMMARY_FOOTER, SUMMARY_HEADER, summary_line};

/// Runs scenarios closed loop (ECU + plant) on the in-process bus.
///
/// With --open-loop, the paper's runs with Table 1's settings applied
/// directly to the plant (no ECU, no bus). Writes each run's CSV (and with
/// --log its candump trace) into --out and prints the summary: settled
/// speeds, SOC, fuel, Table 2's figures raw and corrected for the battery
/// (SAE J1711), the mode sequence.
#[derive(clap::Args)]
pub struct Args {
    /// Built-in scenario (engine-drive, recharge, synergy, udds, hwfet), a scenario file, or "all".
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
    #[arg(long, value_parser = sim_length_s, requires = "open_loop")]
    duration_s: Option<f64>,
    /// The interface named on the trace's lines (where a replay goes).
    #[arg(long, default_value = "vcan0")]
    channel: String,
    /// The plant's step, ms: 1, 2, 5 or 10, each held to the reference's
    /// figures (docs/speed.md). Default: the vehicle file's (the paper's
    /// car: 1 ms, the reference, whose traces and CSVs are pinned).
    #[arg(long)]
    step_ms: Option<u64>,
    /// Secures the rig's frames with SecOC (#31) under this key file's keys
    /// (`hev keys new`): the ECU provisioned, the plant and the driver keyed.
    #[arg(long)]
    keys: Option<PathBuf>,
    #[command(flatten)]
    series: SeriesArgs,
    #[command(flatten)]
    clock: ClockArgs,
    #[command(flatten)]
    vehicle: VehicleArgs,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    let params = a.vehicle.load()?;
    let params = match a.step_ms {
        Some(ms) => {
            hev_sim::step::choose(&params, Some(ms), &a.vehicle.sets).map_err(|e| CliError::Usage(e.to_string()))?
        }
        None => params,
    };
    if a.open_loop {
        return run_open_loop(&a.scenario, &a.out, a.duration_s, &params);
    }
    let trace = a.log.then(|| (a.clock.t0_us(), a.channel.as_str(), a.handshake));
    let keys = a.keys.as_deref().map(hev_sim::keys::load).transpose()?;
    closed_loop_runs(&a.scenario, &a.out, trace, a.realtime, &params, &a.series, keys.as_ref()).map(|_| ())
}

/// Runs scenarios closed loop into `out`: each run's CSV (and trace), its
/// summary line, and the record of what it found ([`RUNS_FILE`]). "all"
/// is the paper's results: its three runs, Fig. 8's with ξ = 2.5, and the
/// analytical checks, everything `hev report --results` renders.
pub fn closed_loop_runs(
    which: &str,
    out: &Path,
    log: Option<(u64, &str, bool)>,
    realtime: bool,
    params: &VehicleParams,
    series: &SeriesArgs,
    keys: Option<&hev_protocol::secured::RigKeys>,
) -> Result<PaperResults, CliError> {
    let all = which == "all";
    let names: Vec<String> =
        if all { BUILT_IN.iter().map(|(n, _)| n.to_string()).collect() } else { vec![which.to_string()] };
    let mut scenarios = names
        .iter()
        .map(|n| Scenario::load(n).map(|sc| (sc, None)))
        .collect::<Result<Vec<(Scenario, Option<VehicleParams>)>, _>>()?;
    if all {
        let (sc, p) = results::fig8_variant(params)?;
        scenarios.push((sc, Some(p)));
    }
    create_dir(out)?;
    let basis = FuelBasis::of(params)?;
    let mut done = Vec::new();
    println!("{SUMMARY_HEADER}");
    for (sc, variant) in scenarios {
        let params = variant.as_ref().unwrap_or(params);
        // a variant is another vehicle: its own fuel basis
        let basis = if variant.is_some() { FuelBasis::of(params)? } else { basis };
        // the variant is a check of Fig. 8, not one of the paper's traces
        let log = log.filter(|_| variant.is_none());
        let mut trace = if log.is_some() { Some(create(&out.join(format!("{}.log", sc.name)))?) } else { None };
        let t0 = std::time::Instant::now();
        let tr = trace.as_mut().zip(log).map(|(w, (t0_us, channel, handshake))| closed_loop::Trace {
            out: w as &mut dyn Write,
            t0_us,
            channel,
            handshake,
        });
        let r = closed_loop::run_with(&sc, params, hev_ecu::Calibration::default(), tr, realtime, keys)?;
        if let Some(w) = trace.as_mut() {
            w.flush().map_err(|source| CliError::Output { path: out.join(format!("{}.log", sc.name)), source })?;
        }
        let wall = t0.elapsed().as_secs_f64();
        let csv_name = series.write(out, &sc.name, &r.result.samples)?;
        let csv = out.join(&csv_name);
        let s = summarise(&r.result);
        let modes: Vec<&str> = r.modes.iter().map(|m| m.name()).collect();
        println!("{}", summary_line(&sc.name, &r.result, &modes, &basis));
        if let Some(c) = &sc.speed_trace {
            let p = if sc.mode_request == "AUTO" {
                hev_sim::cycle_results::Powertrain::Hybrid
            } else {
                hev_sim::cycle_results::Powertrain::Conventional
            };
            let j = hev_sim::cycle_results::judge(c, p, &r, &basis);
            let t = j.tracking;
            println!(
                "  {}: EPA tolerance (±2 mph within ±1 s): {} violations, {:.1} s outside; speed error max {:.2} m/s, rms {:.2} m/s; {} mode switches",
                sc.name, t.violations, t.violation_s, t.max_abs_error_mps, t.rms_error_mps, j.mode_switches
            );
        }
        eprintln!(
            "  {}: {} frames, {:.0}x real time, energy residual {:.1e}, series {}",
            sc.name,
            r.frames,
            sc.duration_s / wall,
            s.energy_residual_rel,
            if csv_name.is_empty() { "none".into() } else { csv.display().to_string() }
        );
        if realtime {
            let (p50, p99, max) = r.lateness_us;
            println!("  {}: real time, 10 ms tick lateness p50 {p50} us, p99 {p99} us, max {max} us", sc.name);
        }
        done.push((RunRecord::of(&sc.name, &csv_name, &r, &basis), r));
    }
    println!("{SUMMARY_FOOTER} (eta_chg = {:.3})", basis.charge_path_efficiency);
    let paper: Vec<(&RunRecord, &hev_sim::closed_loop::ClosedLoop)> = done.iter().map(|(a, b)| (a, b)).collect();
    let checks = if all { results::checks(params, &paper)? } else { Vec::new() };
    let record = PaperResults {
        version: results::RESULTS_VERSION,
        vehicle: params.clone(),
        basis,
        runs: done.into_iter().map(|(rec, _)| rec).collect(),
        checks,
    };
    if let Some((xi2, xi25)) = record.fig8_mg_rpm() {
        println!("  Fig. 8's MG speed: {xi2:.0} rpm with xi = 2, {xi25:.0} rpm with xi = 2.5 (the paper: 3850)");
    }
    if all {
        let count = |v| record.checks.iter().filter(|c| c.verdict == v).count();
        println!(
            "  checks: {} PASS, {} FAIL, {} identities (hold by construction)",
            count(Verdict::Pass),
            count(Verdict::Fail),
            count(Verdict::Identity)
        );
    }
    results::save(&out.join(results::RUNS_FILE), &record)?;
    Ok(record)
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
    create_dir(out)?;
    let basis = FuelBasis::of(params)?;
    println!("{SUMMARY_HEADER}");
    for run in runs {
        let r = run.run(params, duration_s.unwrap_or(run.default_duration_s()))?;
        write_samples(&out.join(format!("{}-open-loop.csv", run.name())), &r.samples)?;
        let modes = [run.mode().name()];
        println!("{}", summary_line(run.name(), &r, &modes, &basis));
        let s = summarise(&r);
        eprintln!(
            "  {}: open loop, xi = {}, energy residual {:.1e}",
            run.name(),
            params.psd.ring_to_sun_ratio,
            s.energy_residual_rel
        );
    }
    println!("{SUMMARY_FOOTER} (eta_chg = {:.3})", basis.charge_path_efficiency);
    Ok(())
}
