//! Scenario files: driver inputs over time.
use std::path::Path;

use hev_protocol::messages::DriverCommandModeRequest;
use serde::Deserialize;

use crate::cycle::{Cycle, CycleError};

/// A run: what the driver does, and for how long.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// Length.
    pub duration_s: f64,
    /// SOC at the start.
    pub initial_soc_pct: f64,
    /// AUTO, CHARGING, ICE_ONLY, SYNERGY or MANUAL.
    pub mode_request: String,
    /// Throttle profile: `[time_s, throttle_pct]` points, held between them
    /// (none when a driver follows a `cycle`).
    #[serde(default)]
    pub throttle: Vec<[f64; 2]>,
    /// Brake pedal profile, `[time_s, brake_pct]` points held between them
    /// (optional: no braking).
    #[serde(default)]
    pub brake: Vec<[f64; 2]>,
    /// Road grade.
    pub grade_pct: f64,
    /// Tail wind.
    pub wind_speed_mps: f64,
    /// A drive cycle to follow instead of the pedal profiles: `udds`,
    /// `hwfet`, or a `time_s,speed_mps` CSV (relative to the scenario file).
    #[serde(default)]
    pub cycle: Option<String>,
    /// The cycle itself, loaded with the scenario.
    #[serde(skip)]
    pub speed_trace: Option<Cycle>,
}

/// Why a scenario did not load; each names the file (or built-in) it came from.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// Neither a built-in name nor a readable file.
    #[error(
        "{origin}: not a built-in scenario (engine-drive, recharge, synergy, udds, hwfet) and not a readable file: {source}"
    )]
    Read {
        /// What was asked for.
        origin: String,
        /// Why the file could not be read.
        source: std::io::Error,
    },
    /// Not TOML of a scenario's shape.
    #[error("{origin}: {message}")]
    Parse {
        /// The file.
        origin: String,
        /// The parser's words (line, column, key).
        message: String,
    },
    /// The drive cycle did not load (its error names the file and line).
    #[error(transparent)]
    Cycle(#[from] CycleError),
    /// A value out of its range.
    #[error("{origin}: {what}")]
    Invalid {
        /// The file.
        origin: String,
        /// Which key, and what it must be.
        what: String,
    },
}

/// SOC a cycle starts from unless its scenario says otherwise: the ECU's
/// charge-sustaining target (`Calibration::soc_target_pct`).
pub const CYCLE_INITIAL_SOC_PCT: f64 = 55.0;

/// The paper's three runs, built in.
pub const BUILT_IN: [(&str, &str); 3] = [
    ("engine-drive", include_str!("../scenarios/engine-drive.toml")),
    ("recharge", include_str!("../scenarios/recharge.toml")),
    ("synergy", include_str!("../scenarios/synergy.toml")),
];

impl Scenario {
    /// Parses and checks a scenario; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let s: Scenario = toml::from_str(text)
            .map_err(|e| ScenarioError::Parse { origin: origin.to_string(), message: e.to_string() })?;
        s.check(origin)?;
        Ok(s)
    }

    /// Checks the values (as a file's are checked on load), for a scenario
    /// changed after loading (a sweep's `scenario.*` keys); `origin` names it.
    pub fn check(&self, origin: &str) -> Result<(), ScenarioError> {
        let s = self;
        let bad = |what: &str| Err(ScenarioError::Invalid { origin: origin.to_string(), what: what.to_string() });
        if !(s.duration_s.is_finite() && s.duration_s > 0.0 && s.duration_s <= 36_000.0) {
            return bad("duration_s must be in (0, 36000]");
        }
        if !(0.0..=100.0).contains(&s.initial_soc_pct) {
            return bad("initial_soc_pct must be in [0, 100]");
        }
        if s.mode_code().is_none() {
            return bad("mode_request must be AUTO, CHARGING, ICE_ONLY, SYNERGY or MANUAL");
        }
        if s.throttle.is_empty() && s.cycle.is_none() {
            return bad("throttle needs at least one [time_s, pct] point (or a cycle to follow)");
        }
        if s.cycle.is_some() && !(s.throttle.is_empty() && s.brake.is_empty()) {
            return bad("a scenario with a cycle has its pedals from the driver model: no throttle or brake profile");
        }
        for (i, [t, p]) in s.throttle.iter().enumerate() {
            if !t.is_finite() || !(0.0..=100.0).contains(p) {
                return bad(&format!("throttle point {i} must have a finite time and 0..100 %"));
            }
            if i > 0 && *t <= s.throttle[i - 1][0] {
                return bad(&format!("throttle point {i}: times must increase"));
            }
        }
        for (i, [t, p]) in s.brake.iter().enumerate() {
            if !t.is_finite() || !(0.0..=100.0).contains(p) {
                return bad(&format!("brake point {i} must have a finite time and 0..100 %"));
            }
            if i > 0 && *t <= s.brake[i - 1][0] {
                return bad(&format!("brake point {i}: times must increase"));
            }
        }
        if !(-30.0..=30.0).contains(&s.grade_pct) || !(-50.0..=50.0).contains(&s.wind_speed_mps) {
            return bad("grade_pct must be in [-30, 30] and wind_speed_mps in [-50, 50]");
        }
        Ok(())
    }

    /// A built-in scenario by name (the paper's three runs, the cycles
    /// `udds` and `hwfet`), a cycle file (`*.csv`) or a scenario file.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some((_, text)) = BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            return Self::parse(text, name_or_path);
        }
        if name_or_path.ends_with(".csv") || Cycle::built_in(name_or_path).is_some() {
            return Ok(Self::following(Cycle::load(name_or_path)?, CYCLE_INITIAL_SOC_PCT));
        }
        let p = Path::new(name_or_path);
        let text = std::fs::read_to_string(p)
            .map_err(|source| ScenarioError::Read { origin: name_or_path.to_string(), source })?;
        let mut sc = Self::parse(&text, name_or_path)?;
        if let Some(c) = &sc.cycle {
            let base = p.parent().unwrap_or(Path::new("."));
            let at = if Cycle::built_in(c).is_some() { c.clone() } else { base.join(c).to_string_lossy().into_owned() };
            let trace = Cycle::load(&at)?;
            sc.duration_s = sc.duration_s.min(trace.duration_s());
            sc.speed_trace = Some(trace);
        }
        Ok(sc)
    }

    /// A cycle driven in AUTO from `initial_soc_pct`, flat and calm, for the
    /// cycle's length.
    pub fn following(cycle: Cycle, initial_soc_pct: f64) -> Self {
        Scenario {
            name: cycle.name.clone(),
            duration_s: cycle.duration_s(),
            initial_soc_pct,
            mode_request: "AUTO".into(),
            throttle: Vec::new(),
            brake: Vec::new(),
            grade_pct: 0.0,
            wind_speed_mps: 0.0,
            cycle: Some(cycle.name.clone()),
            speed_trace: Some(cycle),
        }
    }

    /// The mode request as DRIVER_Command carries it.
    pub fn mode_request(&self) -> DriverCommandModeRequest {
        DriverCommandModeRequest::from_raw(self.mode_code().unwrap_or(0))
    }

    /// The mode request's raw DBC value.
    pub fn mode_code(&self) -> Option<u64> {
        match self.mode_request.as_str() {
            "AUTO" => Some(0),
            "CHARGING" => Some(1),
            "ICE_ONLY" => Some(2),
            "SYNERGY" => Some(3),
            "MANUAL" => Some(4),
            _ => None,
        }
    }

    /// Throttle at a time (held from each point to the next).
    pub fn throttle_at(&self, t_s: f64) -> f64 {
        held_at(&self.throttle, t_s)
    }

    /// Brake pedal at a time (held from each point to the next; 0 before
    /// the first and without a profile).
    pub fn brake_at(&self, t_s: f64) -> f64 {
        if self.brake.first().is_none_or(|p| p[0] > t_s) { 0.0 } else { held_at(&self.brake, t_s) }
    }
}

/// A profile's value at `t_s`: each point's value holds until the next.
fn held_at(points: &[[f64; 2]], t_s: f64) -> f64 {
    let mut v = points.first().map_or(0.0, |p| p[1]);
    for [t, p] in points {
        if *t <= t_s {
            v = *p;
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_ins_parse() {
        for (n, _) in BUILT_IN {
            Scenario::load(n).unwrap();
        }
    }

    #[test]
    fn bad_files_are_named() {
        let e = Scenario::parse("name='x'\nduration_s=-1\ninitial_soc_pct=50\nmode_request='AUTO'\nthrottle=[[0,5]]\ngrade_pct=0\nwind_speed_mps=0", "f.toml").unwrap_err();
        let e = e.to_string();
        assert!(e.contains("f.toml") && e.contains("duration_s"), "{e}");
        let e = Scenario::parse("name='x'", "g.toml").unwrap_err().to_string();
        assert!(e.contains("g.toml") && e.contains("missing"), "{e}");
    }
}
