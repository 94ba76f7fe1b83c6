//! Arguments shared by the commands, and the value parsers that check a
//! range once, where clap reads it (a value out of range is a usage error,
//! exit 2, naming the option).
use std::path::{Path, PathBuf};
use std::time::Duration;

use hev_plant::VehicleParams;

use crate::error::CliError;

/// The vehicle and its overrides, shared by every command that simulates.
#[derive(clap::Args)]
pub struct VehicleArgs {
    /// Vehicle file (default: the paper's).
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Parameter overrides, section.key=VALUE with a TOML value (a number,
    /// true/false, a "string", an [array]); repeatable.
    #[arg(long = "set")]
    pub sets: Vec<String>,
    /// The PSD's ring-to-sun ratio ξ (the same as --set psd.ring_to_sun_ratio=X).
    #[arg(long)]
    pub ring_sun_ratio: Option<f64>,
}

impl VehicleArgs {
    /// The vehicle file (or the paper's) with the overrides, validated.
    pub fn load(&self) -> Result<VehicleParams, CliError> {
        let mut sets = self.sets.clone();
        if let Some(xi) = self.ring_sun_ratio {
            sets.push(format!("psd.ring_to_sun_ratio={xi:?}"));
        }
        Ok(hev_plant::load::load_vehicle(self.vehicle.as_deref(), &sets)?)
    }
}

/// What a run's time series is written as.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum SeriesFormat {
    /// CSV, every float in its shortest round-trip form (the report reads it).
    Csv,
    /// Parquet, one DOUBLE column per CSV column (polars, pandas, DuckDB).
    Parquet,
    /// None: the summary only.
    None,
}

/// A run's time series: how often, and as what.
#[derive(clap::Args)]
pub struct SeriesArgs {
    /// The time series' sample period, ms: a multiple of the ECU's 10 ms
    /// (default 10: every tick). The summary is the same at any period.
    #[arg(long, default_value_t = 10, value_parser = sample_ms)]
    pub sample_ms: u64,
    /// The time series as csv (default), parquet, or none.
    #[arg(long, value_enum, default_value = "csv")]
    pub series: SeriesFormat,
}

fn sample_ms(s: &str) -> Result<u64, String> {
    let ms: u64 = s.trim().parse().map_err(|_| format!("{s:?} is not a whole number of ms"))?;
    if ms == 0 || !ms.is_multiple_of(10) || ms > 3_600_000 {
        return Err(format!("{ms} ms: the samples are the ECU's 10 ms ticks; give a multiple of 10 up to an hour"));
    }
    Ok(ms)
}

impl Default for SeriesArgs {
    /// Every tick, as CSV (what the report reads).
    fn default() -> Self {
        SeriesArgs { sample_ms: 10, series: SeriesFormat::Csv }
    }
}

impl SeriesArgs {
    /// Writes `samples` (one per 10 ms tick) as `dir/stem.csv` or
    /// `.parquet`, every `sample_ms`; returns the file's name ("" for none).
    pub fn write(&self, dir: &Path, stem: &str, samples: &[hev_plant::Sample]) -> Result<String, CliError> {
        let every = usize::try_from(self.sample_ms / 10).unwrap_or(usize::MAX);
        match self.series {
            SeriesFormat::None => Ok(String::new()),
            SeriesFormat::Csv => {
                let name = format!("{stem}.csv");
                let path = dir.join(&name);
                let mut w = crate::error::create(&path)?;
                hev_plant::runs::write_csv(&mut w, samples.iter().step_by(every))
                    .and_then(|()| std::io::Write::flush(&mut w))
                    .map_err(|source| CliError::Output { path, source })?;
                Ok(name)
            }
            SeriesFormat::Parquet => {
                let name = format!("{stem}.parquet");
                hev_sweep::table::write_series(&dir.join(&name), samples.iter().step_by(every))?;
                Ok(name)
            }
        }
    }
}

/// The clock of a trace's timestamps.
#[derive(clap::Args)]
pub struct ClockArgs {
    /// Time of the run's start in the trace, seconds since the Unix epoch
    /// (default: now), so ASC and BLF conversions carry a real date; give a
    /// fixed value for traces that must compare byte for byte.
    #[arg(long, value_parser = epoch_us)]
    t0: Option<u64>,
}

impl ClockArgs {
    /// The trace's time of simulated 0, µs since the epoch.
    pub fn t0_us(&self) -> u64 {
        self.t0.unwrap_or_else(hev_sim::closed_loop::epoch_now_us)
    }
}

/// A number as an option gives it (`what` names what it should be).
fn number(s: &str, what: &str) -> Result<f64, String> {
    s.parse().map_err(|_| format!("{s:?} is not {what}"))
}

/// Seconds since the epoch in [0, 1e11), as µs.
fn epoch_us(s: &str) -> Result<u64, String> {
    let t = number(s, "a number of seconds")?;
    if t.is_finite() && (0.0..1e11).contains(&t) {
        Ok((t * 1e6).round() as u64)
    } else {
        Err(format!("must be seconds since the epoch in [0, 1e11), is {t}"))
    }
}

/// A number in `lo..=hi` (finite).
fn in_range(s: &str, lo: f64, hi: f64) -> Result<f64, String> {
    let x = number(s, "a number")?;
    if x.is_finite() && (lo..=hi).contains(&x) { Ok(x) } else { Err(format!("must be in [{lo}, {hi}], is {x}")) }
}

/// A state of charge, %.
pub fn soc_pct(s: &str) -> Result<f64, String> {
    in_range(s, 0.0, 100.0)
}

/// An ECMS equivalence factor, J of fuel per J of battery.
pub fn equivalence_factor(s: &str) -> Result<f64, String> {
    in_range(s, 0.0, 100.0)
}

/// A length of wall time given by a user: more than 0, at most a year.
pub fn wall_time(s: &str) -> Result<Duration, String> {
    hev_host::pacing::duration_from_s(number(s, "a number of seconds")?).map_err(|e| e.to_string())
}

/// A simulated length: more than 0, at most 10 h.
pub fn sim_length_s(s: &str) -> Result<f64, String> {
    let x = number(s, "a number of seconds")?;
    if x.is_finite() && x > 0.0 && x <= 36_000.0 { Ok(x) } else { Err(format!("must be in (0, 36000], is {x}")) }
}

/// SCHED_FIFO's priorities.
pub fn rt_priority(s: &str) -> Result<i32, String> {
    let p: i32 = s.parse().map_err(|_| format!("{s:?} is not a whole number"))?;
    if (1..=99).contains(&p) { Ok(p) } else { Err(format!("must be in 1..=99, is {p}")) }
}

/// Runs this process under SCHED_FIFO at the priority, if one was given.
pub fn set_rt_priority(priority: Option<i32>) -> Result<(), CliError> {
    let Some(priority) = priority else { return Ok(()) };
    hev_host::pacing::set_realtime_priority(priority).map_err(|e| CliError::Usage(e.to_string()))?;
    // A real-time process with its pages locked in; without the right to
    // lock them (CAP_SYS_NICE alone) it runs on, and says what it lacks.
    if let Err(e) = hev_host::pacing::lock_memory() {
        eprintln!(
            "warning: --rt-priority: cannot lock the process in memory ({e}): a page fault can still delay a step"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_are_checked_where_they_are_read() {
        assert_eq!(soc_pct("55"), Ok(55.0));
        for bad in ["-1", "100.5", "nan", "inf", "x"] {
            assert!(soc_pct(bad).is_err(), "{bad}");
        }
        assert_eq!(epoch_us("1765000000"), Ok(1_765_000_000_000_000));
        assert!(epoch_us("1e11").is_err() && epoch_us("-1").is_err());
        assert_eq!(wall_time("1.5"), Ok(Duration::from_millis(1500)));
        assert!(wall_time("1e20").is_err() && wall_time("0").is_err());
        assert!(sim_length_s("36000").is_ok() && sim_length_s("36001").is_err() && sim_length_s("0").is_err());
        assert!(rt_priority("99").is_ok() && rt_priority("0").is_err() && rt_priority("100").is_err());
    }
}
