//! `hev-plant`: the paper's runs, open loop.
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use hev_plant::Environment;
use hev_plant::runs::{self, PaperRun};

#[derive(Parser)]
#[command(
    name = "hev-plant",
    about = "HEV plant model (Ali et al.): the paper's runs with Table 1's settings, open loop"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Runs engine-drive, recharge or synergy and prints its summary.
    Run {
        /// engine-drive | recharge | synergy
        run: String,
        /// Vehicle file (default: the built-in paper vehicle).
        #[arg(long)]
        vehicle: Option<PathBuf>,
        /// Writes every 10 ms sample here.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Overrides the PSD's ring-to-sun ratio xi.
        #[arg(long)]
        ring_sun_ratio: Option<f64>,
        /// Overrides any parameter: section.key=value (repeatable).
        #[arg(long = "set")]
        sets: Vec<String>,
        /// Run length.
        #[arg(long)]
        duration_s: Option<f64>,
    },
}

fn main() -> ExitCode {
    let Cli { cmd: Cmd::Run { run, vehicle, csv, ring_sun_ratio, mut sets, duration_s } } = Cli::parse();
    let Some(which) = PaperRun::from_name(&run) else {
        eprintln!("hev-plant: unknown run {run:?}; expected engine-drive, recharge or synergy");
        return ExitCode::from(2);
    };
    if let Some(xi) = ring_sun_ratio {
        sets.push(format!("psd.ring_to_sun_ratio={xi:?}"));
    }
    let params = match hev_plant::load::load_vehicle(vehicle.as_deref(), &sets) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("hev-plant: {e}");
            return ExitCode::from(2);
        }
    };
    let duration = duration_s.unwrap_or(which.default_duration_s());
    if !(duration.is_finite() && duration > 0.0 && duration <= 36_000.0) {
        eprintln!("hev-plant: --duration-s must be in (0, 36000], is {duration}");
        return ExitCode::from(2);
    }
    let result = match runs::run_open_loop(&params, &which.actuators(), &Environment::default(), duration, 0.01) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("hev-plant: {e}");
            return ExitCode::FAILURE;
        }
    };
    if let Some(path) = csv {
        let file = match std::fs::File::create(&path) {
            Ok(f) => f,
            Err(e) => {
                eprintln!("hev-plant: {}: {e}", path.display());
                return ExitCode::FAILURE;
            }
        };
        if let Err(e) = runs::write_csv(std::io::BufWriter::new(file), &result.samples) {
            eprintln!("hev-plant: {}: {e}", path.display());
            return ExitCode::FAILURE;
        }
    }
    let s = runs::summarise(&result);
    println!("run                      {} ({} s, xi = {})", which.name(), duration, params.psd.ring_to_sun_ratio);
    println!("engine speed, settled    {:.0} rpm", s.settled_engine_speed_rpm);
    println!("carrier speed, settled   {:.0} rpm", s.settled_carrier_speed_rpm);
    println!("MG speed, settled        {:.0} rpm", s.settled_mg_speed_rpm);
    println!("vehicle speed, final     {:.1} km/h", s.final_vehicle_speed_kph);
    println!("SOC                      {:.2} % -> {:.2} %", s.soc_start_pct, s.soc_end_pct);
    println!("fuel used                {:.1} g over {:.0} m", s.fuel_used_g, s.distance_m);
    match s.fuel_consumption_g_per_kwh {
        Some(v) => println!("fuel consumption         {v:.1} g/kWh (fuel per energy delivered to the wheels)"),
        None => println!("fuel consumption         - (no energy delivered to the wheels)"),
    }
    match s.mileage_km_per_l {
        Some(v) => println!("mileage                  {v:.2} km/L"),
        None => println!("mileage                  - (no fuel used)"),
    }
    println!("energy balance residual  {:.2e} of the sources", s.energy_residual_rel);
    ExitCode::SUCCESS
}
