//! Sweeps (#16): many closed-loop runs of the rig, one summary row each.
//!
//! - [`spec`]: a sweep file — scenarios times a grid or a Latin hypercube
//!   over `--set` keys — expanded into runs;
//! - [`run`]: one run ([`RunSpec`]), keyed by a hash of its parameters, and
//!   its summary ([`Row`]); a run that fails is a row with its error;
//! - [`table`]: rows as a Parquet table, read back to resume;
//! - [`run_local`]: the runs on all cores (rayon), with the table
//!   rewritten as rows finish, so that an interrupted sweep keeps them.
//!
//! The Python package (`python/hevrig`) runs the same [`RunSpec`]s on a Dask
//! cluster's workers and writes the same table.
pub mod run;
pub mod spec;
pub mod table;

use std::path::Path;
use std::time::{Duration, Instant};

use rayon::prelude::*;

pub use run::{METRICS, Row, RunError, RunSpec, run_one};
pub use spec::{SpecError, SweepSpec};
pub use table::TableError;

/// What a sweep did.
#[derive(Clone, Debug, PartialEq)]
pub struct Done {
    /// Rows the table held before (kept, not run again).
    pub kept: usize,
    /// Runs made now.
    pub ran: usize,
    /// Of those, rows with an error.
    pub failed: usize,
}

/// The runs of `plan` (whose keys are `keys`) not in `existing`, in plan order.
pub fn missing<'a>(plan: &'a [RunSpec], keys: &[String], existing: &[Row]) -> Vec<&'a RunSpec> {
    let have: std::collections::HashSet<&str> = existing.iter().map(|r| r.key.as_str()).collect();
    plan.iter().zip(keys).filter(|(_, k)| !have.contains(k.as_str())).map(|(r, _)| r).collect()
}

/// `rows` with one row per key (the first): those of `keys` (a plan's) in
/// that order, then any others (a table kept from a larger plan) by key.
pub fn in_key_order(keys: &[String], rows: Vec<Row>) -> Vec<Row> {
    let mut by_key: std::collections::BTreeMap<String, Row> = std::collections::BTreeMap::new();
    for r in rows {
        by_key.entry(r.key.clone()).or_insert(r);
    }
    let mut out: Vec<Row> = keys.iter().filter_map(|k| by_key.remove(k)).collect();
    out.extend(by_key.into_values());
    out
}

/// Runs the sweep on this machine, `jobs` threads (0: all cores), into the
/// Parquet table `out`. Rows already in `out` are kept and their runs not
/// made again; the table is rewritten every `checkpoint` while runs finish,
/// and at the end, in plan order.
pub fn run_local(
    spec: &SweepSpec,
    out: &Path,
    jobs: usize,
    checkpoint: Duration,
    mut progress: impl FnMut(usize, usize),
) -> Result<Done, TableError> {
    let plan = spec.runs();
    // Each key hashes the vehicle file's contents: computed once per run here.
    let keys: Vec<String> = plan.iter().map(RunSpec::key).collect();
    let columns = spec.swept_keys();
    let existing = if out.exists() { table::read(out, &columns)? } else { Vec::new() };
    let kept = existing.len();
    let todo: Vec<RunSpec> = missing(&plan, &keys, &existing).into_iter().cloned().collect();
    let pool =
        rayon::ThreadPoolBuilder::new().num_threads(jobs).build().map_err(|e| TableError::Threads(e.to_string()))?;
    let mut rows = existing;
    let mut ran = 0;
    let mut last = Instant::now();
    // Chunks of a few runs per thread: rows are saved between chunks.
    let chunk = pool.current_num_threads().max(1) * 4;
    for part in todo.chunks(chunk) {
        let new: Vec<Row> = pool.install(|| part.par_iter().map(|r| run::row(r, &columns)).collect());
        ran += new.len();
        rows.extend(new);
        progress(ran, todo.len());
        if last.elapsed() >= checkpoint {
            table::write(out, &columns, &rows)?;
            last = Instant::now();
        }
    }
    let failed = rows[kept..].iter().filter(|r| r.error.is_some()).count();
    table::write(out, &columns, &in_key_order(&keys, rows))?;
    Ok(Done { kept, ran, failed })
}
