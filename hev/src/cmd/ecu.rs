//! `hev ecu`: the firmware's core and driver on a SocketCAN interface.
use std::path::{Path, PathBuf};
use std::time::Duration;

use crate::args::{rt_priority, set_rt_priority, wall_time};
use crate::error::CliError;

/// Runs the ECU firmware on a SocketCAN interface (e.g. vcan0), real time.
///
/// The same core and driver as on a chip. Its records (calibration, fault
/// memory) are kept in --storage, by default the user's state folder.
#[derive(clap::Args)]
pub struct Args {
    /// The interface.
    #[arg(long)]
    can: String,
    /// Stops after this long (default: runs until killed).
    #[arg(long, value_parser = wall_time)]
    duration_s: Option<Duration>,
    /// Folder for the calibration and fault memory records (default:
    /// $XDG_STATE_HOME/hev/ecu, or ~/.local/state/hev/ecu; printed at start).
    #[arg(long)]
    storage: Option<PathBuf>,
    /// Step on each PLANT_Sync at its simulated time instead of the wall clock.
    #[arg(long)]
    lockstep: bool,
    /// Run under SCHED_FIFO at this priority (1-99), ahead of ordinary processes.
    #[arg(long, value_parser = rt_priority)]
    rt_priority: Option<i32>,
    /// The controller's clock at the start, ms (default 0). Its u32 of
    /// milliseconds wraps after 49.7 days; 4294367296 puts the wrap 10
    /// minutes into the run (ci/soak checks that nothing happens there).
    #[arg(long, default_value_t = 0)]
    clock_start_ms: u64,
    /// Provisions the ECU's SecOC keys (#31) from this key file (`hev keys
    /// new`) into its records before it starts: it then authenticates
    /// DRIVER_Command and PLANT_Battery and secures its commands. The
    /// records keep them: a later start without --keys is still secured.
    #[arg(long)]
    keys: Option<PathBuf>,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    hev_host::stop_on_signals();
    set_rt_priority(a.rt_priority)?;
    let storage = a.storage.or_else(hev_host::storage::default_dir).ok_or_else(|| {
        CliError::Usage("no --storage DIR, and neither XDG_STATE_HOME nor HOME to keep the records in".into())
    })?;
    if let Some(file) = &a.keys {
        let keys = hev_sim::keys::load(file)?;
        let trip = hev_host::storage::provision_secoc(&storage, &keys)?;
        eprintln!("hev ecu: SecOC keys provisioned from {} (trip counter {trip})", file.display());
    }
    ecu(&a.can, a.duration_s, &storage, a.lockstep, a.clock_start_ms)
}

fn ecu(
    can: &str,
    duration: Option<Duration>,
    storage: &Path,
    lockstep: bool,
    clock_start_ms: u64,
) -> Result<(), CliError> {
    let identity = hev_ecu::diag::Identity { software_version: crate::SOFTWARE_VERSION, ..Default::default() };
    let r = hev_host::ecu_host::run(can, storage, duration, lockstep, identity, clock_start_ms)?;
    println!(
        "hev ecu on {can}: {} steps, {} frames in, {} out ({} refused), {} dropped by the kernel, mode {:?}, {} DTCs, {} diagnostic requests, {} resets, {} records written, {} steps over budget (longest {} us), step lateness p50 {} us p99 {} us max {} us, per step {:.1} socket calls and {:.1} wake-ups",
        r.steps,
        r.received,
        r.sent,
        r.send_failed,
        r.kernel_drops,
        r.mode,
        r.dtcs,
        r.diag_requests,
        r.resets,
        r.records_written,
        r.deadline_misses,
        r.longest_step_us,
        r.lateness_us.0,
        r.lateness_us.1,
        r.lateness_us.2,
        r.socket_calls as f64 / r.steps.max(1) as f64,
        r.wakeups as f64 / r.steps.max(1) as f64,
    );
    let s = r.secoc;
    if s.provisioned {
        let (d, b) = (s.driver, s.battery);
        println!(
            "hev ecu SecOC: cycle {:?}, DRIVER_Command {} verified {} refused {} unpaired, PLANT_Battery {} verified {} refused {} unpaired",
            s.cycle, d.verified, d.failed, d.unpaired, b.verified, b.failed, b.unpaired
        );
    } else {
        println!("hev ecu SecOC: not provisioned (no keys: frames not authenticated)");
    }
    Ok(())
}
