//! `hev busload`: the DBC's schedule as bus load.
use hev_protocol::busload;

use crate::error::CliError;

/// Bus load of the DBC's schedule at 500 kbit/s and 1 Mbit/s.
#[derive(clap::Args)]
pub struct Args {}

/// Runs it.
pub fn exec(_: Args) -> Result<(), CliError> {
    println!("{:<24} {:>5} {:>6} {:>5} {:>9}", "message", "id", "cycle", "bits", "bit/s");
    for r in busload::rows() {
        println!("{:<24} 0x{:03X} {:>4}ms {:>5} {:>9.0}", r.name, r.id, r.cycle_ms, r.bits, r.bits_per_s);
    }
    println!("worst-case bit stuffing, every cyclic frame at its GenMsgCycleTime");
    println!("load at 500 kbit/s: {:.1} %", busload::load(500_000.0) * 100.0);
    println!("load at 1 Mbit/s:   {:.1} %", busload::load(1_000_000.0) * 100.0);
    Ok(())
}
