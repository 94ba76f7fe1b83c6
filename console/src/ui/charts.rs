//! The rolling charts: engine, MG and vehicle speed; SOC.
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Style};
use ratatui::symbols;
use ratatui::widgets::{Axis, Block, Borders, Chart, Dataset, GraphType};

use crate::history::History;
use crate::theme;

fn line<'a>(name: &'static str, colour: Color, data: &'a [(f64, f64)]) -> Dataset<'a> {
    Dataset::default()
        .name(name)
        .marker(symbols::Marker::Braille)
        .graph_type(GraphType::Line)
        .style(Style::default().fg(colour))
        .data(data)
}

pub(super) fn draw(h: &History, f: &mut ratatui::Frame, area: Rect) {
    let cols = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Percentage(60), Constraint::Percentage(40)])
        .split(area);
    let (t0, t1) = h.span_s();
    let eng = h.series(|p| p.engine_rpm);
    let mg = h.series(|p| p.mg_rpm);
    let veh = h.series(|p| p.vehicle_kph * 20.0);
    let soc = h.series(|p| p.soc_pct);
    let speeds =
        vec![line("engine", theme::ENGINE, &eng), line("MG", theme::MG, &mg), line("km/h x20", theme::VEHICLE, &veh)];
    let (lo, hi) = eng.iter().chain(&mg).chain(&veh).fold((0.0f64, 1000.0f64), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let time_axis = || {
        Axis::default()
            .bounds([t0, t1.max(t0 + 1.0)])
            .labels([format!("{t0:.0} s"), format!("{:.0} s", t1.max(t0 + 1.0))])
    };
    // the legend always shown, whatever the terminal's size
    let always = (Constraint::Ratio(1, 1), Constraint::Ratio(1, 1));
    f.render_widget(
        Chart::new(speeds)
            .block(Block::default().borders(Borders::ALL).title("speeds, rpm (last 60 s)"))
            .x_axis(time_axis())
            .y_axis(Axis::default().bounds([lo, hi]).labels([format!("{lo:.0}"), format!("{hi:.0}")]))
            .hidden_legend_constraints(always),
        cols[0],
    );
    let (slo, shi) = soc.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
    let (slo, shi) = if slo <= shi { (slo - 0.5, shi + 0.5) } else { (0.0, 100.0) };
    f.render_widget(
        Chart::new(vec![line("SOC", theme::SOC, &soc)])
            .block(Block::default().borders(Borders::ALL).title("SOC, %"))
            .x_axis(time_axis())
            .y_axis(Axis::default().bounds([slo, shi]).labels([format!("{slo:.1}"), format!("{shi:.1}")]))
            .hidden_legend_constraints(always),
        cols[1],
    );
}
