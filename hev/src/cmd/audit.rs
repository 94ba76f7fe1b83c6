//! `hev audit`: the checks that could fail, on a vehicle.
use hev_plant::VehicleParams;

use crate::args::VehicleArgs;
use crate::error::CliError;

/// The checks that could fail, on a vehicle (exit 1 if any fails).
///
/// Energy balances recomputed from the logged signals, closed forms (top
/// speed, converter stall, MG no-load, coast-down), step halving, each with
/// its tolerance (try plant/vehicles/broken/tr3.toml).
#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    vehicle: VehicleArgs,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    audit(&a.vehicle.load()?)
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
