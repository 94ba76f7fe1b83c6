//! Scenario files: driver inputs over time.
use std::path::Path;

use hev_protocol::messages::DriverCommandModeRequest;
use serde::Deserialize;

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
    /// Throttle profile: `[time_s, throttle_pct]` points, held between them.
    pub throttle: Vec<[f64; 2]>,
    /// Brake pedal profile, `[time_s, brake_pct]` points held between them
    /// (optional: no braking).
    #[serde(default)]
    pub brake: Vec<[f64; 2]>,
    /// Road grade.
    pub grade_pct: f64,
    /// Tail wind.
    pub wind_speed_mps: f64,
}

/// Why a scenario did not load; each names the file (or built-in) it came from.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// Neither a built-in name nor a readable file.
    #[error("{origin}: not a built-in scenario (engine-drive, recharge, synergy) and not a readable file: {source}")]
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
    /// A value out of its range.
    #[error("{origin}: {what}")]
    Invalid {
        /// The file.
        origin: String,
        /// Which key, and what it must be.
        what: String,
    },
}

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
        if s.throttle.is_empty() {
            return bad("throttle needs at least one [time_s, pct] point");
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
        Ok(s)
    }

    /// A built-in scenario by name, or a file.
    pub fn load(name_or_path: &str) -> Result<Self, ScenarioError> {
        if let Some((_, text)) = BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            return Self::parse(text, name_or_path);
        }
        let p = Path::new(name_or_path);
        let text = std::fs::read_to_string(p)
            .map_err(|source| ScenarioError::Read { origin: name_or_path.to_string(), source })?;
        Self::parse(&text, name_or_path)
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
