//! `hev`: the HEV rig's one command. Each subcommand is a module of its own
//! under `cmd/` with its clap `Args` and an `exec` that turns them into
//! library calls (as cargo's `commands/`): runs in process (`hev_sim`), the
//! ECU and plant on SocketCAN (`hev_host`), the report (`hev_report`), the
//! console (`hev_console`), decode/encode of candump lines. Exit codes: 0
//! done, 1 failed, 2 bad usage or input (a file, key or value it names).
use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod args;
mod cmd;
mod error;
mod lines;
mod summary;

use error::CliError;

/// `hev --version`: the crate version, the git commit it was built from and
/// the first 8 bytes of the DBC's SHA-256.
const VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (commit ",
    env!("HEV_GIT_COMMIT"),
    ", dbc/hev.dbc sha256 ",
    env!("HEV_DBC_SHA256"),
    ")"
);

/// What the ECU answers to 0x22 F195 (SoftwareVersion): the version and
/// the commit of `hev --version`.
pub(crate) const SOFTWARE_VERSION: &str =
    concat!("hev ", env!("CARGO_PKG_VERSION"), " commit ", env!("HEV_GIT_COMMIT"));

#[derive(Parser)]
#[command(name = "hev", version = VERSION, about = "HEV hardware-in-the-loop rig: ECU firmware + plant model over CAN")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// One line each in `hev --help`; `hev help CMD` has the rest.
#[derive(Subcommand)]
enum Cmd {
    Run(cmd::run::Args),
    Decode(cmd::decode::Args),
    Encode(cmd::encode::Args),
    Ecu(cmd::ecu::Args),
    Plant(cmd::plant::Args),
    Fil(cmd::fil::Args),
    Report(cmd::report::Args),
    Console(cmd::console::Args),
    Busload(cmd::busload::Args),
    Audit(cmd::audit::Args),
    Cycles(cmd::cycles::Args),
    Sweep(cmd::sweep::Args),
    Diag(cmd::diag::Args),
    A2l(cmd::a2l::Args),
    Keys(cmd::keys::Args),
}

impl Cmd {
    /// Its name on the command line (and in its error messages) and what it does.
    fn exec(self) -> (&'static str, Result<(), CliError>) {
        match self {
            Cmd::Run(a) => ("run", cmd::run::exec(a)),
            Cmd::Decode(a) => ("decode", cmd::decode::exec(a)),
            Cmd::Encode(a) => ("encode", cmd::encode::exec(a)),
            Cmd::Ecu(a) => ("ecu", cmd::ecu::exec(a)),
            Cmd::Plant(a) => ("plant", cmd::plant::exec(a)),
            Cmd::Fil(a) => ("fil", cmd::fil::exec(a)),
            Cmd::Report(a) => ("report", cmd::report::exec(a)),
            Cmd::Console(a) => ("console", cmd::console::exec(a)),
            Cmd::Busload(a) => ("busload", cmd::busload::exec(a)),
            Cmd::Audit(a) => ("audit", cmd::audit::exec(a)),
            Cmd::Cycles(a) => ("cycles", cmd::cycles::exec(a)),
            Cmd::Sweep(a) => ("sweep", cmd::sweep::exec(a)),
            Cmd::Diag(a) => ("diag", cmd::diag::exec(a)),
            Cmd::A2l(a) => ("a2l", cmd::a2l::exec(a)),
            Cmd::Keys(a) => ("keys", cmd::keys::exec(a)),
        }
    }
}

fn main() -> ExitCode {
    let (name, result) = Cli::parse().cmd.exec();
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("hev {name}: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
