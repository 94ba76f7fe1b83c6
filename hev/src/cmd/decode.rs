//! `hev decode`: candump lines with the DBC.
use std::path::PathBuf;

use crate::error::CliError;
use crate::lines;

/// Decodes candump log lines (stdin or a file) with the DBC.
///
/// One frame a line, its signals named and scaled, E2E and range failures
/// flagged; a line that cannot be decoded is reported with its number and
/// counted (exit 1).
#[derive(clap::Args)]
pub struct Args {
    /// A candump log file; stdin if absent.
    file: Option<PathBuf>,
    /// One JSON object a line.
    #[arg(long)]
    json: bool,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    lines::decode(a.file.as_deref(), a.json)
}
