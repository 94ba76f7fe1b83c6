//! The bus monitor: every ID with its count, rate, period, jitter and last
//! payload, the bytes that changed in the last second highlighted.
use embedded_can::nb::Can;
use ratatui::layout::{Constraint, Rect};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Cell, Row, Table};

use crate::app::Console;
use crate::theme;

pub(super) fn draw<B: Can>(c: &Console<B>, f: &mut ratatui::Frame, area: Rect)
where
    B::Error: std::fmt::Debug,
{
    let rows = c.paused.clone().unwrap_or_else(|| c.monitor_rows());
    let title = format!(
        "Bus monitor: {} IDs, node {}{}  (b charts  n node  p pause)",
        rows.len(),
        c.node_filter(),
        if c.paused.is_some() { "  PAUSED" } else { "" }
    );
    let table = Table::new(
        rows.iter().map(|r| {
            let bytes = (0..r.data.len() / 2).map(|k| {
                let byte = r.data[2 * k..2 * k + 2].to_string();
                if r.changed.get(k) == Some(&true) { Span::styled(byte, theme::CHANGED) } else { Span::raw(byte) }
            });
            Row::new(vec![
                Cell::from(format!("{:03X}", r.id)),
                Cell::from(r.name.split_once('_').map_or(r.name, |x| x.1)),
                Cell::from(format!("{:>7}", r.count)),
                Cell::from(format!("{:>5.0}", r.rate_hz)),
                Cell::from(format!("{:>6.1}", r.period_ms)),
                Cell::from(format!("{:>5.2}", r.jitter_ms)),
                Cell::from(Line::from(bytes.collect::<Vec<_>>())),
            ])
        }),
        [
            Constraint::Length(3),
            Constraint::Length(15),
            Constraint::Length(7),
            Constraint::Length(5),
            Constraint::Length(6),
            Constraint::Length(5),
            Constraint::Min(16),
        ],
    )
    .header(Row::new(vec!["ID", "message", "count", "Hz", "ms", "σ ms", "data"]).style(theme::HEADER))
    .block(Block::default().borders(Borders::ALL).title(title));
    f.render_widget(table, area);
}
