//! Scenario files: driver inputs over time.
use std::path::Path;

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
    /// Road grade.
    pub grade_pct: f64,
    /// Tail wind.
    pub wind_speed_mps: f64,
}

/// The paper's three runs, built in.
pub const BUILT_IN: [(&str, &str); 3] = [
    ("engine-drive", include_str!("../scenarios/engine-drive.toml")),
    ("recharge", include_str!("../scenarios/recharge.toml")),
    ("synergy", include_str!("../scenarios/synergy.toml")),
];

impl Scenario {
    /// Parses and checks a scenario; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, String> {
        let s: Scenario = toml::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
        let bad = |what: &str| Err(format!("{origin}: {what}"));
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
        if !(-30.0..=30.0).contains(&s.grade_pct) || !(-50.0..=50.0).contains(&s.wind_speed_mps) {
            return bad("grade_pct must be in [-30, 30] and wind_speed_mps in [-50, 50]");
        }
        Ok(s)
    }

    /// A built-in scenario by name, or a file.
    pub fn load(name_or_path: &str) -> Result<Self, String> {
        if let Some((_, text)) = BUILT_IN.iter().find(|(n, _)| *n == name_or_path) {
            return Self::parse(text, name_or_path);
        }
        let p = Path::new(name_or_path);
        let text = std::fs::read_to_string(p).map_err(|e| {
            format!(
                "{name_or_path}: not a built-in scenario (engine-drive, recharge, synergy) and not a readable file: {e}"
            )
        })?;
        Self::parse(&text, name_or_path)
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
        let mut v = self.throttle[0][1];
        for [t, p] in &self.throttle {
            if *t <= t_s {
                v = *p;
            }
        }
        v
    }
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
        assert!(e.contains("f.toml") && e.contains("duration_s"), "{e}");
        let e = Scenario::parse("name='x'", "g.toml").unwrap_err();
        assert!(e.contains("g.toml") && e.contains("missing"), "{e}");
    }
}
