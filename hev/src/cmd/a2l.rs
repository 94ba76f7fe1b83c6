//! `hev a2l`: the ECU's A2L (ASAM MCD-2 MC) for a calibration tool on XCP.
use std::io::Write as _;
use std::path::PathBuf;

use crate::error::{CliError, create};

/// Writes the ECU's A2L, for measuring and calibrating it with XCP on CAN
/// (pyxcp, CANape, INCA).
///
/// A MEASUREMENT per live value and a CHARACTERISTIC per calibration field
/// of dbc/diagnostics.toml, at the addresses the ECU's XCP slave serves, the
/// EPK of this build (what `hev ecu` answers to GET_ID), the memory
/// segments and pages, DAQ and XCP_ON_CAN (XCP_Command 0x7F0, XCP_Response
/// 0x7F1).
#[derive(clap::Args)]
pub struct Args {
    /// Where to write it (default: standard output).
    #[arg(long, short)]
    out: Option<PathBuf>,
    /// The EPK to write in place of this build's (the ECU's F195,
    /// SoftwareVersion, e.g. the firmware image's).
    #[arg(long)]
    epk: Option<String>,
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    let text = hev_host::a2l::write(a.epk.as_deref().unwrap_or(crate::SOFTWARE_VERSION));
    match a.out {
        Some(path) => {
            let mut w = create(&path)?;
            w.write_all(text.as_bytes())
                .and_then(|()| w.flush())
                .map_err(|source| CliError::Output { path: path.clone(), source })
        }
        None => {
            print!("{text}");
            Ok(())
        }
    }
}
