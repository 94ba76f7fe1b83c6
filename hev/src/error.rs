//! Why a command failed, and the exit code it gives: 0 done, 1 failed, 2
//! bad usage or input (a file, key or value it names).
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use hev_plant::runs::write_csv;

/// Why a command failed; [`CliError::exit_code`] tells usage from failure.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error("{0}")]
    Usage(String),
    #[error(transparent)]
    Vehicle(#[from] hev_plant::load::LoadError),
    #[error(transparent)]
    Scenario(#[from] hev_sim::ScenarioError),
    #[error("{path}: {source}")]
    Input { path: PathBuf, source: std::io::Error },
    #[error("{path}: {source}")]
    Output { path: PathBuf, source: std::io::Error },
    #[error("{failed} of {total} checks failed")]
    Audit { failed: usize, total: usize },
    #[error("{count} line(s) not {what}")]
    Lines { count: u64, what: &'static str },
    #[error(transparent)]
    Sim(#[from] hev_sim::SimError),
    #[error(transparent)]
    Results(#[from] hev_sim::results::ResultsError),
    #[error("{0}")]
    Step(#[from] hev_plant::StepError),
    #[error(transparent)]
    Host(#[from] hev_host::HostError),
    #[error(transparent)]
    Report(#[from] hev_report::ReportError),
    #[error(transparent)]
    Console(#[from] hev_console::ConsoleError),
    #[error(transparent)]
    SweepSpec(#[from] hev_sweep::SpecError),
    #[error(transparent)]
    SweepTable(#[from] hev_sweep::TableError),
    /// A diagnostic request the ECU refused or did not answer.
    #[error("{0}")]
    Diag(String),
    /// A SecOC key file that cannot be read or written (`--keys`, `hev keys`).
    #[error(transparent)]
    Keys(#[from] hev_sim::keys::KeyFileError),
}

impl CliError {
    /// 2 for what the user gave (options, files, values), 1 for failures.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Usage(_)
            | CliError::Vehicle(_)
            | CliError::Scenario(_)
            | CliError::Input { .. }
            | CliError::SweepSpec(_)
            | CliError::Keys(_) => 2,
            _ => 1,
        }
    }
}

/// A file to write, named in the error if it cannot be made.
pub fn create(path: &Path) -> Result<BufWriter<File>, CliError> {
    File::create(path).map(BufWriter::new).map_err(|source| CliError::Output { path: path.to_path_buf(), source })
}

/// A run's samples as CSV (hev_plant's columns).
pub fn write_samples(path: &Path, samples: &[hev_plant::Sample]) -> Result<(), CliError> {
    let w = create(path)?;
    write_csv(w, samples).map_err(|source| CliError::Output { path: path.to_path_buf(), source })
}

/// The folder a command writes into, made if missing.
pub fn create_dir(path: &Path) -> Result<(), CliError> {
    std::fs::create_dir_all(path).map_err(|source| CliError::Output { path: path.to_path_buf(), source })
}
