//! The charts' history: the plant's main signals every 100 ms over the
//! last minute.
use std::collections::VecDeque;

/// How long the charts look back, s.
const SPAN_S: f64 = 60.0;

/// One sample of the charts (NaN where the message was not fresh).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct HistoryPoint {
    /// Since the console started.
    pub(crate) t_s: f64,
    pub(crate) engine_rpm: f64,
    pub(crate) mg_rpm: f64,
    pub(crate) vehicle_kph: f64,
    pub(crate) soc_pct: f64,
}

#[derive(Default)]
pub(crate) struct History {
    points: VecDeque<HistoryPoint>,
}

impl History {
    pub(crate) fn push(&mut self, p: HistoryPoint) {
        self.points.push_back(p);
        while self.points.front().is_some_and(|q| p.t_s - q.t_s > SPAN_S) {
            self.points.pop_front();
        }
    }

    /// The time span to draw, s: the last minute.
    pub(crate) fn span_s(&self) -> (f64, f64) {
        let t1 = self.points.back().map(|p| p.t_s).unwrap_or(0.0);
        ((t1 - SPAN_S).max(0.0), t1)
    }

    /// One signal's (t, value) points where it was known.
    pub(crate) fn series(&self, f: impl Fn(&HistoryPoint) -> f64) -> Vec<(f64, f64)> {
        self.points.iter().filter(|p| f(p).is_finite()).map(|p| (p.t_s, f(p))).collect()
    }
}
