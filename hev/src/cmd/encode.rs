//! `hev encode`: JSON lines to candump lines.
use crate::error::CliError;
use crate::lines;

/// Encodes JSON lines into candump lines with the DBC's range checks.
///
/// Each stdin line is `{"name": MESSAGE, "signals": {SIGNAL: value or
/// choice name}}`; signals left out are 0. E2E fields are written as given,
/// unless --e2e.
#[derive(clap::Args)]
pub struct Args {
    /// Fill each frame's alive counter and CRC (AUTOSAR E2E Profile 11,
    /// the message's E2EDataId), one counter sequence per message.
    #[arg(long)]
    e2e: bool,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    lines::encode(a.e2e)
}
