//! `hev plant`: the plant (and the scenario's DRIVER) on a SocketCAN
//! interface; what it and `hev fil` write and print.
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use hev_host::plant_host::{PlantHostOptions, Timing};
use hev_plant::VehicleParams;
use hev_sim::scenario::Scenario;

use crate::args::{ClockArgs, VehicleArgs, rt_priority, set_rt_priority};
use crate::error::{CliError, create};
use crate::summary::{SUMMARY_HEADER, summary_line_of};

/// Runs the plant on a SocketCAN interface (e.g. vcan0) for a scenario.
///
/// It plays the scenario's DRIVER node too, unless --no-driver (a console
/// or a replayed trace drives). Real time on the wall clock, or --lockstep
/// with `hev ecu --lockstep` (PLANT_Sync / ECU_SyncAck): deterministic.
#[derive(clap::Args)]
pub struct Args {
    /// Built-in scenario or a scenario file (its length, initial SOC, driver inputs).
    scenario: String,
    /// The interface.
    #[arg(long)]
    can: String,
    /// Lockstep with the ECU (PLANT_Sync / ECU_SyncAck): deterministic, as fast as the ECU answers.
    #[arg(long)]
    lockstep: bool,
    /// Leave the DRIVER frames to another node (console, replayed trace).
    #[arg(long)]
    no_driver: bool,
    /// candump-format trace of every frame sent and received.
    #[arg(long)]
    log: Option<PathBuf>,
    /// CSV of the run (every 10 ms).
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Run under SCHED_FIFO at this priority (1-99), ahead of ordinary processes.
    #[arg(long, value_parser = rt_priority)]
    rt_priority: Option<i32>,
    /// SecOC (#31): secures the plant and the driver node with this key
    /// file's keys (`hev keys new`; the ECU's `hev ecu --keys` the same file).
    #[arg(long)]
    keys: Option<PathBuf>,
    /// Lockstep: the trace's time of simulated 0 (real time uses the wall clock).
    #[command(flatten)]
    clock: ClockArgs,
    #[command(flatten)]
    vehicle: VehicleArgs,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    let params = a.vehicle.load()?;
    set_rt_priority(a.rt_priority)?;
    hev_host::stop_on_signals();
    let files = PlantFiles { log: a.log, csv: a.csv, t0_us: a.clock.t0_us() };
    let keys = a.keys.as_deref().map(hev_sim::keys::load).transpose()?;
    plant(&a.scenario, &a.can, a.lockstep, !a.no_driver, files, &params, keys.as_ref())
}

fn plant(
    scenario: &str,
    can: &str,
    lockstep: bool,
    drive: bool,
    files: PlantFiles,
    params: &VehicleParams,
    keys: Option<&hev_protocol::secured::RigKeys>,
) -> Result<(), CliError> {
    let sc = Scenario::load(scenario)?;
    let mut trace = files.open_trace()?;
    let mut csv = files.open_csv()?;
    let r = hev_host::plant_host::run(PlantHostOptions {
        iface: can,
        channel: can,
        scenario: &sc,
        drive,
        timing: if lockstep { Timing::Lockstep } else { Timing::RealTime },
        params,
        log: trace.as_mut().map(|w| w as &mut dyn Write),
        csv: csv.as_mut().map(|w| w as &mut dyn Write),
        t0_us: files.t0_us,
        ack_timeout: std::time::Duration::from_millis(200),
        keys,
    })?;
    files.flush_trace(trace)?;
    print_plant_run(&sc, &r, files.csv.as_deref(), can, lockstep, params)
}

/// What `hev plant` writes: its trace (with its clock) and its CSV.
pub struct PlantFiles {
    /// The trace.
    pub log: Option<PathBuf>,
    /// The CSV.
    pub csv: Option<PathBuf>,
    /// The trace's time of simulated 0.
    pub t0_us: u64,
}

impl PlantFiles {
    /// The trace, if `--log` asked for one.
    pub fn open_trace(&self) -> Result<Option<BufWriter<File>>, CliError> {
        self.log.as_deref().map(create).transpose()
    }

    /// The CSV, if `--csv` asked for one: the plant writes its rows as it
    /// takes each sample.
    pub fn open_csv(&self) -> Result<Option<BufWriter<File>>, CliError> {
        self.csv.as_deref().map(create).transpose()
    }

    /// Writes out what the trace holds.
    pub fn flush_trace(&self, trace: Option<BufWriter<File>>) -> Result<(), CliError> {
        if let (Some(mut w), Some(path)) = (trace, self.log.as_ref()) {
            w.flush().map_err(|source| CliError::Output { path: path.clone(), source })?;
        }
        Ok(())
    }
}

/// A plant process's report: its CSV, the run's summary line and the bus's.
pub fn print_plant_run(
    sc: &Scenario,
    r: &hev_host::plant_host::PlantRun,
    csv: Option<&Path>,
    can: &str,
    lockstep: bool,
    params: &VehicleParams,
) -> Result<(), CliError> {
    if let (Some(path), Some(e)) = (csv, r.csv_error.as_ref()) {
        let source = std::io::Error::new(e.kind(), e.to_string());
        return Err(CliError::Output { path: path.to_path_buf(), source });
    }
    let basis = hev_sim::results::FuelBasis::of(params)?;
    println!("{SUMMARY_HEADER}");
    println!("{}", summary_line_of(&sc.name, &r.summary, &r.modes.joined(), &basis));
    // simulated time reached (a run stopped by a signal ends early) over wall time
    let speed = r.simulated_s / r.wall_s;
    if lockstep {
        println!(
            "lockstep on {can}: {speed:.1}x real time, {} frames out, {} in, {} dropped by the kernel, {} ticks unanswered, sync round trip p50 {} us p99 {} us max {} us, per tick {:.1} socket calls and {:.1} wake-ups",
            r.frames_sent,
            r.frames_received,
            r.kernel_drops,
            r.ack_timeouts,
            r.round_trip_us.0,
            r.round_trip_us.1,
            r.round_trip_us.2,
            r.socket_calls as f64 / r.ticks.max(1) as f64,
            r.wakeups as f64 / r.ticks.max(1) as f64,
        );
    } else {
        println!(
            "real time on {can}: {} frames out, {} in, {} dropped by the kernel, tick lateness p50 {} us p99 {} us max {} us, {} deadline misses",
            r.frames_sent,
            r.frames_received,
            r.kernel_drops,
            r.lateness_us.0,
            r.lateness_us.1,
            r.lateness_us.2,
            r.deadline_misses
        );
    }
    if let Some(s) = r.secoc {
        let (c, m, d) = (s.actuator_command, s.mg_command, s.driver_command);
        println!(
            "SecOC: ECU_ActuatorCommand {} verified {} refused {} unpaired, ECU_MgCommand {} verified {} refused {} unpaired, DRIVER_Command {} verified {} refused {} unpaired, syncs {} taken {} refused",
            c.verified,
            c.failed,
            c.unpaired,
            m.verified,
            m.failed,
            m.unpaired,
            d.verified,
            d.failed,
            d.unpaired,
            s.syncs,
            s.syncs_refused
        );
    }
    Ok(())
}
