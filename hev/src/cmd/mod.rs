//! One module per subcommand: its clap `Args` (with its help) and `exec`.
pub mod a2l;
pub mod audit;
pub mod busload;
pub mod console;
pub mod cycles;
pub mod decode;
pub mod diag;
pub mod ecu;
pub mod encode;
pub mod fil;
pub mod keys;
pub mod plant;
pub mod report;
pub mod run;
pub mod sweep;
