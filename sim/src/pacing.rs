//! Real-time pacing on absolute deadlines: tick k is due at start + k ×
//! period, so a late wake-up delays one tick, never the ones after it.
use std::time::{Duration, Instant};

use crate::histogram::MicrosHistogram;

/// A wall-clock schedule and the lateness it saw.
pub struct Pacer {
    start: Instant,
    lateness_us: MicrosHistogram,
    /// Ticks that began more than a period late.
    pub misses: u64,
    period: Duration,
}

impl Pacer {
    /// A schedule starting now with ticks every `period`.
    pub fn new(period: Duration) -> Self {
        Self::starting_at(Instant::now(), period)
    }

    /// A schedule from `start` (shared with other clocks of the process).
    pub fn starting_at(start: Instant, period: Duration) -> Self {
        Pacer { start, lateness_us: MicrosHistogram::default(), misses: 0, period }
    }

    /// When the schedule started.
    pub fn start(&self) -> Instant {
        self.start
    }

    /// Sleeps until `at` after the start (no-op if that has passed); returns
    /// how late the wake-up was and records it (a tick more than a period
    /// late counts as a miss).
    pub fn wait_until(&mut self, at: Duration) -> Duration {
        let deadline = self.start + at;
        if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let late = Instant::now().saturating_duration_since(deadline);
        self.lateness_us.record(late.as_micros() as u64);
        if late > self.period {
            self.misses += 1;
        }
        late
    }

    /// Lateness p50, p99 and max, µs (exact below 2 ms, within 1/64 above:
    /// [`MicrosHistogram`]).
    pub fn lateness_us(&self) -> (u64, u64, u64) {
        self.lateness_us.percentiles()
    }
}
