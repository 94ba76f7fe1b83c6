//! Real-time settings of a host process: the pacing (`hev_sim::pacing`,
//! shared with the in-process loop), lengths given by a user, SCHED_FIFO.
use std::time::Duration;

pub use hev_sim::pacing::Pacer;

/// A length of wall time no process runs for.
#[derive(Debug, PartialEq, thiserror::Error)]
#[error("must be a number of seconds in (0, 31622400], is {0}")]
pub struct NotAWallTime(pub f64);

/// Wall time from seconds given by a user: refuses NaN, negative and
/// absurd lengths (more than a year), saying which lengths it takes (the
/// caller names the option: clap does, for `--duration-s`).
pub fn duration_from_s(s: f64) -> Result<Duration, NotAWallTime> {
    if s.is_finite() && s > 0.0 && s <= 366.0 * 86_400.0 {
        Ok(Duration::from_secs_f64(s))
    } else {
        Err(NotAWallTime(s))
    }
}

/// Why the process could not be made real-time.
#[derive(Debug, thiserror::Error)]
pub enum RealtimeError {
    /// Not one of SCHED_FIFO's priorities.
    #[error("--rt-priority must be in 1..=99, is {0}")]
    Priority(i32),
    /// The kernel refused.
    #[error(
        "--rt-priority {priority}: cannot switch to SCHED_FIFO ({source}); it needs root or CAP_SYS_NICE (sudo setcap cap_sys_nice+ep target/release/hev)"
    )]
    Refused {
        /// The priority asked for.
        priority: i32,
        /// The kernel's answer.
        source: std::io::Error,
    },
}

/// Runs this process under `SCHED_FIFO` at `priority` (1..=99), as a HIL
/// bench runs its real-time nodes: ahead of every ordinary process, so a
/// busy machine (or a bus flood's generator) cannot delay its ticks.
/// Needs root or `CAP_SYS_NICE`; the error says so.
#[allow(unsafe_code)]
pub fn set_realtime_priority(priority: i32) -> Result<(), RealtimeError> {
    if !(1..=99).contains(&priority) {
        return Err(RealtimeError::Priority(priority));
    }
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: a plain system call on this process with a valid parameter.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(RealtimeError::Refused { priority, source: std::io::Error::last_os_error() });
    }
    Ok(())
}

/// Locks every page the process has and will have into memory
/// (`mlockall(MCL_CURRENT | MCL_FUTURE)`), as a real-time node on a bench
/// does: a step then never waits for a page to be read in (the first steps
/// of a binary on a network or 9p file system waited over 1 ms for their
/// code, and set the DeadlineMiss DTC). Needs root, CAP_IPC_LOCK or a large
/// enough RLIMIT_MEMLOCK; the error is the kernel's.
#[allow(unsafe_code)]
pub fn lock_memory() -> std::io::Result<()> {
    // SAFETY: a plain system call on this process with valid flags.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Puts the calling thread back under the ordinary scheduler
/// (`SCHED_OTHER`), whatever the process was given: for the work beside a
/// real-time loop that must not take its CPU (a thread inherits its
/// creator's policy). Lowering a policy needs no privilege; an error is
/// ignored, as the thread then runs as it would have.
#[allow(unsafe_code)]
pub fn run_this_thread_as_ordinary() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: a plain system call on the calling thread with a valid parameter.
    let _ = unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
}
