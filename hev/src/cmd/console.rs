//! `hev console`: drive and watch the car live in the terminal.
use std::fs::File;
use std::path::PathBuf;

use crate::args::{VehicleArgs, soc_pct};
use crate::error::CliError;

/// Drive and watch the car live in the terminal.
///
/// On a SocketCAN interface (--can vcan0) the console is the DRIVER node
/// beside the ECU and plant processes; without it, it starts the ECU and
/// plant in process, on the vehicle given (--vehicle, --set).
#[derive(clap::Args)]
pub struct Args {
    /// The interface; without it the console starts the ECU and plant in process.
    #[arg(long)]
    can: Option<String>,
    /// Watches only: sends no DRIVER frames, so it can sit beside a plant that drives (`hev plant` without --no-driver).
    #[arg(long, requires = "can")]
    listen_only: bool,
    /// Writes the driver frames it sends (candump format), for replay.
    #[arg(long)]
    record_inputs: Option<PathBuf>,
    /// In process: the battery's SOC at the start.
    #[arg(long, default_value_t = 50.0, value_parser = soc_pct)]
    initial_soc_pct: f64,
    /// In process: the car.
    #[command(flatten)]
    vehicle: VehicleArgs,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    use hev_console::Console;
    use hev_sim::live::InProcessBus;
    let rec = a
        .record_inputs
        .as_ref()
        .map(|p| File::create(p).map_err(|source| CliError::Input { path: p.clone(), source }))
        .transpose()?;
    match a.can {
        Some(iface) => {
            use hev_host::socket::{Accept, SocketBus, Wait};
            let bus = SocketBus::open(&iface, Accept::All, Wait::NonBlocking).map_err(hev_host::HostError::from)?;
            let console = Console::new(bus, &iface, rec);
            hev_console::run(if a.listen_only { console.listen_only() } else { console })?;
        }
        None => {
            let bus = InProcessBus::new(&a.vehicle.load()?, a.initial_soc_pct)?;
            // Its traces name vcan0, where `canplayer` would replay them.
            hev_console::run(Console::new(bus, "in-process rig", rec).with_trace_channel("vcan0"))?;
        }
    }
    Ok(())
}
