//! `hev cycles`: fuel economy on the EPA's cycles.
use std::path::{Path, PathBuf};

use hev_plant::VehicleParams;

use hev_sim::results::{self, CycleRecord, CycleResults, FuelBasis};

use crate::args::{SeriesArgs, VehicleArgs, equivalence_factor, soc_pct};
use crate::error::{CliError, create_dir};

/// Fuel economy on the EPA's cycles: UDDS (city) and HWFET (highway).
///
/// The hybrid (ECU in AUTO, its rules), the hybrid with the ECMS strategy,
/// and the same car as a conventional one (ICE only), closed loop; raw, SAE
/// J1711-corrected and EPA combined figures, tracking against the EPA's
/// ±2 mph / ±1 s tolerance. Prints the table and writes OUT/cycles.csv and
/// each run's CSV.
#[derive(clap::Args)]
pub struct Args {
    /// The cycles: udds, hwfet or time_s,speed_mps CSV files.
    #[arg(default_values_t = ["udds".to_string(), "hwfet".to_string()])]
    cycles: Vec<String>,
    /// SOC at the start of each run.
    #[arg(long, default_value_t = hev_sim::scenario::CYCLE_INITIAL_SOC_PCT, value_parser = soc_pct)]
    initial_soc_pct: f64,
    /// The ECMS car's equivalence factor at the target SOC (J of fuel
    /// per J of battery; default the calibration's).
    #[arg(long, value_parser = equivalence_factor)]
    ecms_equivalence_factor: Option<f64>,
    /// Folder for the CSVs.
    #[arg(long, default_value = "out")]
    out: PathBuf,
    /// The plant's step, ms: 1 (the reference, the vehicle file's), 2, 5 or
    /// 10 (default, unless --set solver.step_s gives one), each held to the
    /// reference's figures (docs/speed.md).
    #[arg(long)]
    step_ms: Option<u64>,
    #[command(flatten)]
    series: SeriesArgs,
    #[command(flatten)]
    vehicle: VehicleArgs,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    let params = hev_sim::step::choose(&a.vehicle.load()?, a.step_ms, &a.vehicle.sets)
        .map_err(|e| CliError::Usage(e.to_string()))?;
    let step_ms = params.solver.step_s * 1000.0 / f64::from(params.solver.substeps);
    eprintln!("  plant step {step_ms} ms");
    run_cycles(&a.cycles, a.initial_soc_pct, a.ecms_equivalence_factor, &a.out, &params, &a.series)?;
    if step_ms > 1.0 + 1e-9 {
        // the fuel figures hold at every validated step; drivability's transients do not
        println!(
            "plant step {step_ms} ms: fuel, SOC and tracking as the 1 ms reference's (within 0.5 %); jerk and band slip \
             are smoothed by the step (UDDS's peak jerk 9 % lower at 10 ms, 4 % at 5 ms, 1 % at 2 ms: docs/speed.md): \
             --step-ms 1 for drivability"
        );
    }
    Ok(())
}

/// Runs every car on every cycle into `out`: each run's CSV, the table,
/// cycles.csv and the record of what they found ([`CYCLES_FILE`]).
pub fn run_cycles(
    cycles: &[String],
    initial_soc_pct: f64,
    ecms_factor: Option<f64>,
    out: &Path,
    params: &VehicleParams,
    series: &SeriesArgs,
) -> Result<CycleResults, CliError> {
    use hev_sim::cycle_results::{self, Powertrain};
    let traces = cycles
        .iter()
        .map(|c| hev_sim::cycle::Cycle::load(c).map_err(|e| CliError::Scenario(e.into())))
        .collect::<Result<Vec<_>, _>>()?;
    create_dir(out)?;
    let basis = FuelBasis::of(params)?;
    let mut records = Vec::new();
    for c in &traces {
        for p in Powertrain::ALL {
            let t0 = std::time::Instant::now();
            let sc = cycle_results::scenario(c, p, initial_soc_pct);
            let mut cal = p.calibration();
            if let (Powertrain::HybridEcms, Some(f)) = (p, ecms_factor) {
                cal.ecms.equivalence_factor = f as f32;
            }
            let (res, r) = cycle_results::run_calibrated(&sc, p, cal, params, &basis)?;
            let csv_name = series.write(out, &format!("{}-{}", c.name, p.name()), &r.result.samples)?;
            eprintln!(
                "  {} {}: {:.0}x real time, series {}",
                c.name,
                p.name(),
                sc.duration_s / t0.elapsed().as_secs_f64(),
                if csv_name.is_empty() { "none".into() } else { out.join(&csv_name).display().to_string() }
            );
            let modes = results::mode_changes(&r.result.samples, &r.modes);
            records.push(CycleRecord { result: res, samples_csv: csv_name, modes });
        }
    }
    let record = CycleResults {
        version: results::RESULTS_VERSION,
        vehicle: params.clone(),
        basis,
        initial_soc_pct,
        runs: records,
    };
    let results = record.results();
    print!("{}", cycle_results::to_table(&results));
    let path = out.join("cycles.csv");
    std::fs::write(&path, cycle_results::to_csv(&results)).map_err(|source| CliError::Output { path, source })?;
    results::save(&out.join(results::CYCLES_FILE), &record)?;
    Ok(record)
}
