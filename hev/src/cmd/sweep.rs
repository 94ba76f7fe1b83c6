//! `hev sweep`: a grid or Latin hypercube of closed-loop runs.
use std::path::{Path, PathBuf};

use crate::error::CliError;

/// A sweep: scenarios times a grid or Latin hypercube over --set keys.
///
/// The sweep file is TOML (docs/sweeps.md); one closed-loop run each, on all
/// cores. Writes a Parquet table of summaries, one row per run keyed by a
/// hash of its parameters; a rerun keeps the rows there and makes only the
/// missing runs. A run that fails is a row with its error.
#[derive(clap::Args)]
pub struct Args {
    /// The sweep file.
    spec: PathBuf,
    /// The table.
    #[arg(long, default_value = "out/sweep.parquet")]
    out: PathBuf,
    /// Threads (default: every core).
    #[arg(long, default_value_t = 0)]
    jobs: usize,
    /// Spreads the runs over a Dask cluster (its scheduler's address,
    /// tcp://HOST:PORT) through the Python package hevrig: the Python of
    /// $HEV_PYTHON (default .venv/bin/python, as ci/setup makes it).
    #[arg(long)]
    dask: Option<String>,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    match &a.dask {
        None => sweep(&a.spec, &a.out, a.jobs),
        Some(address) => sweep_on_dask(&a.spec, &a.out, a.jobs, address),
    }
}

fn sweep(spec: &Path, out: &Path, jobs: usize) -> Result<(), CliError> {
    let spec = hev_sweep::SweepSpec::load(spec)?;
    let total = spec.scenarios.len() * spec.points.len();
    let t0 = std::time::Instant::now();
    let bar = indicatif::ProgressBar::new(total as u64);
    let done =
        hev_sweep::run_local(&spec, out, jobs, std::time::Duration::from_secs(5), |n, _| bar.set_position(n as u64))?;
    bar.finish_and_clear();
    let wall = t0.elapsed().as_secs_f64();
    println!(
        "hev sweep: {} runs: {} kept from {}, {} made ({} failed, their rows say why) in {wall:.1} s ({:.1} runs/s); table {}",
        total,
        done.kept,
        out.display(),
        done.ran,
        done.failed,
        done.ran as f64 / wall.max(1e-9),
        out.display()
    );
    Ok(())
}

/// `hev sweep --dask`: the Python package runs the sweep on the cluster.
fn sweep_on_dask(spec: &Path, out: &Path, jobs: usize, address: &str) -> Result<(), CliError> {
    // Refuse a bad sweep file here, with the same words as a local sweep.
    hev_sweep::SweepSpec::load(spec)?;
    let python = std::env::var_os("HEV_PYTHON").map(PathBuf::from).unwrap_or_else(|| PathBuf::from(".venv/bin/python"));
    let status = std::process::Command::new(&python)
        .args(["-m", "hevrig", "sweep"])
        .arg(spec)
        .arg("--out")
        .arg(out)
        .args(["--dask", address, "--jobs", &jobs.to_string()])
        .status()
        .map_err(|e| {
            CliError::Usage(format!(
                "--dask runs the Python package hevrig with {} ({e}): run ci/setup, or set HEV_PYTHON to a Python that has hevrig",
                python.display()
            ))
        })?;
    if status.success() { Ok(()) } else { Err(CliError::Usage(format!("the Dask sweep failed ({status})"))) }
}
