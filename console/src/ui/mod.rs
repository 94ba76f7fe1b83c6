//! Drawing: one screen from the console's state, one file per panel.
use embedded_can::nb::Can;
use ratatui::layout::{Constraint, Direction, Layout};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Paragraph};

use crate::app::Console;
use crate::theme;

mod charts;
mod monitor;
mod panels;

/// Draws one frame of the screen.
pub fn draw<B: Can>(c: &Console<B>, f: &mut ratatui::Frame)
where
    B::Error: std::fmt::Debug,
{
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Length(1), Constraint::Length(12), Constraint::Min(6), Constraint::Length(2)])
        .split(f.area());
    f.render_widget(Paragraph::new(title_line(c)), rows[0]);
    let cols = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
        .split(rows[1]);
    f.render_widget(
        Paragraph::new(panels::driver_ecu_lines(c)).block(Block::default().borders(Borders::ALL).title("Driver / ECU")),
        cols[0],
    );
    f.render_widget(
        Paragraph::new(panels::car_lines(c)).block(Block::default().borders(Borders::ALL).title("Car")),
        cols[1],
    );
    // rolling charts, or the bus monitor
    if c.monitor {
        monitor::draw(c, f, rows[2]);
    } else {
        charts::draw(&c.history, f, rows[2]);
    }
    f.render_widget(
        Paragraph::new(vec![
            Line::from("Up/Down throttle  a/c/i/s/m AUTO/CHARGING/ICE/SYNERGY/MANUAL  k key  b bus"),
            Line::from("[ ] sun  { } ring band  g MG  Left/Right grade  w/W wind  r rec  q quit"),
        ]),
        rows[3],
    );
}

/// The title bar: the bus, LIVE or BUS SILENT, REC.
fn title_line<B: Can>(c: &Console<B>) -> Line<'static>
where
    B::Error: std::fmt::Debug,
{
    let live =
        if c.silent() { Span::styled(" BUS SILENT ", theme::SILENT) } else { Span::styled(" LIVE ", theme::LIVE) };
    let rec = if c.recorder.recording() { Span::styled(" REC ", theme::REC) } else { Span::raw("") };
    Line::from(vec![Span::raw(format!("hev console on {} ", c.name)), live, Span::raw(" "), rec])
}
