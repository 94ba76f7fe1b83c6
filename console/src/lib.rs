//! `hev console`: drive and watch the car live from a terminal. It is the
//! DRIVER node (throttle, mode request, the paper's sliders in MANUAL,
//! grade and wind) and shows the bus decoded with the DBC: the plant's
//! signals, the ECU's mode, faults and DTCs, E2E and timeout errors, and
//! rolling charts; or (key `b`) a bus monitor: every ID with its count,
//! rate, period, jitter and last payload (the bytes that changed in the
//! last second highlighted), filtered by sending node (`n`), frozen with
//! `p`. On SocketCAN, or on the in-process rig (`hev_sim::live`).
//!
//! In ratatui's own structure: [`app`] is the state (a key maps to an
//! [`app::Action`]), `ui` draws it, one file per panel, `theme` has the
//! styles; `signals`, `traffic`, `history` and `recorder` hold what was
//! seen on the bus.
use std::time::{Duration, Instant};

use embedded_can::nb::Can;
use ratatui::crossterm::event::{self, Event, KeyEventKind};

pub mod app;
mod history;
mod recorder;
mod signals;
mod theme;
mod traffic;
mod ui;

pub use app::{Action, Console, DriverInputs};
pub use traffic::MonitorRow;

/// What stops the console.
#[derive(Debug, thiserror::Error)]
pub enum ConsoleError {
    /// The bus failed.
    #[error("bus {0}")]
    Bus(String),
    /// The terminal failed.
    #[error("terminal: {0}")]
    Terminal(#[from] std::io::Error),
}

/// Runs the console until `q`; restores the terminal in every case.
pub fn run<B: Can>(mut console: Console<B>) -> Result<(), ConsoleError>
where
    B::Error: std::fmt::Debug,
{
    let mut terminal = ratatui::init();
    let result = (|| -> Result<(), ConsoleError> {
        let mut last_draw = Instant::now() - Duration::from_secs(1);
        loop {
            console.pump()?;
            if last_draw.elapsed() >= Duration::from_millis(50) {
                terminal.draw(|f| ui::draw(&console, f))?;
                last_draw = Instant::now();
            }
            if event::poll(Duration::from_millis(5))?
                && let Event::Key(k) = event::read()?
                && k.kind == KeyEventKind::Press
                && !console.key(k.code)
            {
                return Ok(());
            }
        }
    })();
    ratatui::restore();
    console.flush();
    result
}
