//! `hev keys`: SecOC key files (#31).
use std::path::PathBuf;

use crate::error::CliError;

/// SecOC key files: `hev keys new FILE` makes one (three AES-128 keys from
/// the system's random source, a key per sender: the driver, the ECU, the
/// plant), readable by its owner only. `hev run --keys FILE` secures the
/// in-process rig with it. A key is never printed.
#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(clap::Subcommand)]
enum What {
    /// Writes a new key file (refused if FILE exists).
    New {
        /// The file to write.
        file: PathBuf,
    },
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    match a.what {
        What::New { file } => {
            let keys =
                hev_sim::keys::generate().map_err(|source| CliError::Input { path: "/dev/urandom".into(), source })?;
            hev_sim::keys::write_new(&file, &keys)?;
            println!("{}: a new key per sender (driver, ecu, plant), mode 0600", file.display());
            Ok(())
        }
    }
}
