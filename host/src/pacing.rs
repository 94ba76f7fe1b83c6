//! Real-time pacing on absolute deadlines: tick k is due at start + k ×
//! period, so a late wake-up delays one tick, never the ones after it.
use std::time::{Duration, Instant};

/// A wall-clock schedule and the lateness it saw.
pub struct Pacer {
    start: Instant,
    lateness_us: Vec<u64>,
    /// Ticks that began more than a period late.
    pub misses: u64,
    period: Duration,
}

impl Pacer {
    /// A schedule starting now with ticks every `period`.
    pub fn new(period: Duration) -> Self {
        Pacer { start: Instant::now(), lateness_us: Vec::new(), misses: 0, period }
    }

    /// When the schedule started.
    pub fn start(&self) -> Instant {
        self.start
    }

    /// Sleeps until `at` after the start (no-op if that has passed); returns
    /// how late the wake-up was and records it.
    pub fn wait_until(&mut self, at: Duration) -> Duration {
        let deadline = self.start + at;
        if let Some(wait) = deadline.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let late = Instant::now().saturating_duration_since(deadline);
        self.lateness_us.push(late.as_micros() as u64);
        if late > self.period {
            self.misses += 1;
        }
        late
    }

    /// Lateness p50, p99 and max, µs.
    pub fn lateness_us(&self) -> (u64, u64, u64) {
        hev_sim::percentiles(self.lateness_us.clone())
    }
}

/// Wall time from seconds given by a user: refuses NaN, negative and
/// absurd lengths (more than a year) with a message naming the option.
pub fn duration_from_s(option: &str, s: f64) -> Result<Duration, String> {
    if s.is_finite() && s > 0.0 && s <= 366.0 * 86_400.0 {
        Ok(Duration::from_secs_f64(s))
    } else {
        Err(format!("{option} must be a number of seconds in (0, 31622400], is {s}"))
    }
}

/// Runs this process under `SCHED_FIFO` at `priority` (1..=99), as a HIL
/// bench runs its real-time nodes: ahead of every ordinary process, so a
/// busy machine (or a bus flood's generator) cannot delay its ticks.
/// Needs root or `CAP_SYS_NICE`; the error says so.
#[allow(unsafe_code)]
pub fn set_realtime_priority(priority: i32) -> Result<(), String> {
    if !(1..=99).contains(&priority) {
        return Err(format!("--rt-priority must be in 1..=99, is {priority}"));
    }
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: a plain system call on this process with a valid parameter.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        let e = std::io::Error::last_os_error();
        return Err(format!(
            "--rt-priority {priority}: cannot switch to SCHED_FIFO ({e}); it needs root or CAP_SYS_NICE (sudo setcap cap_sys_nice+ep target/release/hev)"
        ));
    }
    Ok(())
}
