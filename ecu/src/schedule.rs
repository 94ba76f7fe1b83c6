//! The 10 ms task's schedule: absolute deadlines (the first step plus whole
//! periods), the step itself in its order (supervision, the mode, the
//! interlocks and ramps, the outbox), and the deadline books.
use crate::faults::Dtc;
use crate::{Ecu, Outbox};

/// The step schedule and its books.
pub(crate) struct Schedule {
    last_step_ms: Option<u32>,
    /// The first step's time: the ECU's start.
    pub(crate) first_step_ms: Option<u32>,
    /// Absolute schedule: first step + k × period.
    next_due_ms: Option<u32>,
    pub(crate) step_count: u32,
    /// Steps that overran their budget.
    pub(crate) deadline_misses: u32,
}

impl Schedule {
    pub(crate) const fn new() -> Self {
        Schedule { last_step_ms: None, first_step_ms: None, next_due_ms: None, step_count: 0, deadline_misses: 0 }
    }
}

impl Ecu {
    /// Steps that overran their budget.
    pub fn deadline_misses(&self) -> u32 {
        self.schedule.deadline_misses
    }

    /// The driver reports a step that took `elapsed_us`.
    pub fn report_step_time(&mut self, now_ms: u32, elapsed_us: u32) {
        if elapsed_us > self.cal.step_budget_us {
            self.schedule.deadline_misses = self.schedule.deadline_misses.saturating_add(1);
            self.set_dtc(Dtc::DeadlineMiss, now_ms, 0);
        }
    }

    /// When the next step is due: on an absolute schedule (the first step
    /// plus whole periods), so a late step does not shift the ones after it.
    /// None before the first step, which is due at once, whatever the
    /// clock reads (the start need not be at 0 ms).
    pub fn poll_at(&self) -> Option<u32> {
        self.schedule.next_due_ms
    }

    /// Whether the step is due at `now_ms`: its deadline reached, on the
    /// clock's circle (the `u32` of milliseconds wraps after 49.7 days).
    pub fn step_due(&self, now_ms: u32) -> bool {
        self.poll_at().is_none_or(|d| now_ms.wrapping_sub(d) as i32 >= 0)
    }

    /// Runs the control task at `now_ms`; returns the frames to send:
    /// supervision, the mode decision, the interlocks and ramps, the outbox.
    #[inline(never)]
    pub fn step(&mut self, now_ms: u32) -> Outbox {
        let period = self.cal.task_period_ms as u32;
        let s = &mut self.schedule;
        let dt_ms = match s.last_step_ms {
            Some(t) => now_ms.wrapping_sub(t).min(100),
            None => period,
        };
        s.last_step_ms = Some(now_ms);
        s.first_step_ms.get_or_insert(now_ms);
        let mut next = s.next_due_ms.map_or(now_ms, |d| d).wrapping_add(period);
        if now_ms.wrapping_sub(next) as i32 >= 0 {
            // more than a period behind: resume from now instead of bursting
            next = now_ms.wrapping_add(period);
        }
        s.next_due_ms = Some(next);
        s.step_count = s.step_count.wrapping_add(1);
        self.supervise(now_ms);
        if self.secoc_provisioned() {
            self.secoc_supervise(now_ms);
        }
        self.operation_cycle();
        let mode = self.decide_mode(now_ms);
        if mode != self.decision.mode {
            let v = &self.inputs.values;
            self.diag.history.push(crate::diag::ModeChange {
                time_ms: now_ms,
                from: self.decision.mode,
                to: mode,
                vehicle_speed_kph: v.vehicle_kph,
                throttle_pct: v.throttle_pct,
            });
            self.decision.mode = mode;
            self.decision.mode_since_ms = now_ms;
        }
        // a tester's actuator test (0x31) in place of Table 1, through the interlocks
        let test = self.actuator_test_target(now_ms);
        let in_mode = test.is_none();
        let target = test.unwrap_or_else(|| self.target(mode));
        self.apply(target, in_mode, dt_ms as f32 / 1000.0, now_ms);
        let out = self.outbox(now_ms);
        // the step's values as it leaves them: XCP's 10 ms event
        self.xcp_sample(now_ms);
        out
    }
}
