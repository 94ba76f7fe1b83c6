//! The console's colours and styles, in one place.
use ratatui::style::{Color, Modifier, Style};

/// The bus is live.
pub(crate) const LIVE: Style = Style::new().fg(Color::Black).bg(Color::Green);
/// Nothing arrived for half a second.
pub(crate) const SILENT: Style = Style::new().fg(Color::White).bg(Color::Red).add_modifier(Modifier::BOLD);
/// Recording.
pub(crate) const REC: Style = Style::new().bg(Color::Red);
/// The ECU's mode.
pub(crate) const MODE: Style = Style::new().add_modifier(Modifier::BOLD).fg(Color::Yellow);
/// A byte that changed in the last second (bus monitor).
pub(crate) const CHANGED: Style = Style::new().fg(Color::Black).bg(Color::Yellow);
/// A table's header row.
pub(crate) const HEADER: Style = Style::new().add_modifier(Modifier::BOLD);
/// The charts' series.
pub(crate) const ENGINE: Color = Color::Cyan;
pub(crate) const MG: Color = Color::Red;
pub(crate) const VEHICLE: Color = Color::Green;
pub(crate) const SOC: Color = Color::Magenta;
