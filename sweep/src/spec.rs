//! Sweep files: which scenarios, which `--set` keys, which values.
//!
//! ```toml
//! scenarios = ["engine-drive", "udds"]     # built-in names or files
//! vehicle = "my-car.toml"                  # optional, relative to this file
//! step_ms = 1                              # optional: the plant's step, ms (default 10)
//! [set]                                    # fixed overrides, every run
//! "scenario.duration_s" = 20
//! [grid]                                   # every combination
//! "vehicle.mass_kg" = [1100, 1200, 1300]
//! "psd.ring_to_sun_ratio" = [2.0, 2.5]
//! # or, instead of [grid], a Latin hypercube:
//! # [lhs]
//! # samples = 50
//! # seed = 1
//! # ranges = { "vehicle.mass_kg" = [1000, 1600] }
//! ```
//!
//! Keys are a vehicle file's `section.key`, `calibration.<field>` of the
//! ECU's calibration, or `scenario.<field>` (`initial_soc_pct`,
//! `duration_s`, `grade_pct`, `wind_speed_mps`). An unknown key is refused
//! here, naming it; a value a run refuses makes that run's row an error.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::run::{RunSpec, format_value, key_exists};

/// The most runs one sweep file may ask for.
pub const MAX_RUNS: usize = 1_000_000;

/// Why a sweep file cannot be used; names the file.
#[derive(Debug, thiserror::Error)]
#[error("{origin}: {message}")]
pub struct SpecError {
    /// The file.
    pub origin: String,
    /// What is wrong, naming the key.
    pub message: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SpecFile {
    scenarios: Vec<String>,
    #[serde(default)]
    vehicle: Option<PathBuf>,
    #[serde(default)]
    set: BTreeMap<String, toml::Value>,
    #[serde(default)]
    grid: BTreeMap<String, Vec<f64>>,
    #[serde(default)]
    lhs: Option<LhsFile>,
    #[serde(default)]
    step_ms: Option<u64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct LhsFile {
    samples: usize,
    #[serde(default)]
    seed: u64,
    ranges: BTreeMap<String, [f64; 2]>,
}

/// A parsed, checked sweep.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepSpec {
    /// The scenarios, each run at every point.
    pub scenarios: Vec<String>,
    /// The vehicle file (None: the paper's).
    pub vehicle: Option<PathBuf>,
    /// Overrides of every run, `(key, value)`.
    pub fixed: Vec<(String, String)>,
    /// The swept keys, in column order.
    pub keys: Vec<String>,
    /// The points: one value per key each.
    pub points: Vec<Vec<f64>>,
    /// The plant's step, ms ([`RunSpec::step_ms`]).
    pub step_ms: Option<u64>,
}

impl SweepSpec {
    /// Parses and checks a sweep; `origin` names it in errors, and relative
    /// paths in it are taken from `base`.
    pub fn parse(text: &str, origin: &str, base: &Path) -> Result<Self, SpecError> {
        let bad = |message: String| SpecError { origin: origin.to_string(), message };
        let f: SpecFile = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        if f.scenarios.is_empty() {
            return Err(bad("scenarios: name at least one scenario".into()));
        }
        let vehicle = f.vehicle.map(|v| if v.is_absolute() { v } else { base.join(v) });
        let mut fixed = Vec::new();
        for (k, v) in &f.set {
            let value = match v {
                toml::Value::String(s) => s.clone(),
                toml::Value::Integer(i) => i.to_string(),
                toml::Value::Float(x) => format_value(*x),
                toml::Value::Boolean(b) => b.to_string(),
                other => return Err(bad(format!("set.{k}: a number or a string, not {}", other.type_str()))),
            };
            fixed.push((k.clone(), value));
        }
        let (keys, points) = match (f.grid.is_empty(), f.lhs) {
            (false, Some(_)) => return Err(bad("give [grid] or [lhs], not both".into())),
            (true, None) => (Vec::new(), vec![Vec::new()]),
            (false, None) => {
                for (k, vs) in &f.grid {
                    if vs.is_empty() {
                        return Err(bad(format!("grid.{k}: no values")));
                    }
                    if let Some(x) = vs.iter().find(|x| !x.is_finite()) {
                        return Err(bad(format!("grid.{k}: {x} is not a finite number")));
                    }
                }
                let n = f.grid.values().try_fold(1usize, |n, vs| n.checked_mul(vs.len()));
                if n.is_none_or(|n| n.saturating_mul(f.scenarios.len()) > MAX_RUNS) {
                    return Err(bad(format!("the grid asks for more than {MAX_RUNS} runs")));
                }
                (f.grid.keys().cloned().collect(), grid_points(&f.grid.values().cloned().collect::<Vec<_>>()))
            }
            (true, Some(l)) => {
                if l.samples == 0 || l.samples.saturating_mul(f.scenarios.len()) > MAX_RUNS {
                    return Err(bad(format!("lhs.samples must be in [1, {MAX_RUNS}] (times the scenarios)")));
                }
                if l.ranges.is_empty() {
                    return Err(bad("lhs.ranges: name at least one key with [low, high]".into()));
                }
                for (k, [lo, hi]) in &l.ranges {
                    if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                        return Err(bad(format!("lhs.ranges.{k}: [{lo}, {hi}] must be finite with low < high")));
                    }
                }
                let ranges: Vec<[f64; 2]> = l.ranges.values().copied().collect();
                (l.ranges.keys().cloned().collect(), latin_hypercube(&ranges, l.samples, l.seed))
            }
        };
        for k in keys.iter().chain(fixed.iter().map(|(k, _)| k)) {
            if !key_exists(k) {
                return Err(bad(format!(
                    "{k}: no such key (a vehicle file's section.key, calibration.<field> or scenario.<field>)"
                )));
            }
        }
        if let Some(k) = fixed.iter().map(|(k, _)| k).find(|k| keys.contains(k)) {
            return Err(bad(format!("{k}: both fixed in [set] and swept")));
        }
        if let Some(ms) = f.step_ms.filter(|ms| !hev_sim::step::VALIDATED_STEPS_MS.contains(ms)) {
            return Err(bad(hev_sim::SimError::StepNotValidated { step_ms: ms }.to_string()));
        }
        Ok(SweepSpec { scenarios: f.scenarios, vehicle, fixed, keys, points, step_ms: f.step_ms })
    }

    /// Reads and parses a sweep file.
    pub fn load(path: &Path) -> Result<Self, SpecError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SpecError { origin: path.display().to_string(), message: format!("cannot read: {e}") })?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::parse(&text, &path.display().to_string(), base)
    }

    /// The swept keys: the table's parameter columns.
    pub fn swept_keys(&self) -> Vec<String> {
        self.keys.clone()
    }

    /// Every run: each scenario at each point, scenario-major.
    pub fn runs(&self) -> Vec<RunSpec> {
        let mut out = Vec::with_capacity(self.scenarios.len() * self.points.len());
        for sc in &self.scenarios {
            for p in &self.points {
                let mut sets = self.fixed.clone();
                sets.extend(self.keys.iter().zip(p).map(|(k, v)| (k.clone(), format_value(*v))));
                out.push(RunSpec {
                    scenario: sc.clone(),
                    vehicle: self.vehicle.clone(),
                    sets,
                    swept: self.keys.iter().cloned().zip(p.iter().copied()).collect(),
                    step_ms: self.step_ms,
                });
            }
        }
        out
    }
}

/// Every combination of the values, the last key fastest.
fn grid_points(values: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let mut points = vec![Vec::new()];
    for vs in values {
        points = points
            .iter()
            .flat_map(|p| {
                vs.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(*v);
                    q
                })
            })
            .collect();
    }
    points
}

/// SplitMix64: a small, fixed generator, so that a seed gives the same
/// design on every machine and version.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in 0..n.
    fn below(&mut self, n: usize) -> usize {
        (self.unit() * n as f64) as usize
    }
}

/// A Latin hypercube of `n` points over `ranges`: each range cut into `n`
/// equal strata, each stratum used by exactly one point, at a uniform
/// position inside it; the strata of each dimension in an independent
/// random order (Fisher–Yates).
fn latin_hypercube(ranges: &[[f64; 2]], n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = SplitMix64(seed);
    let mut points = vec![Vec::with_capacity(ranges.len()); n];
    for [lo, hi] in ranges {
        let mut strata: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            strata.swap(i, rng.below(i + 1));
        }
        for (p, s) in points.iter_mut().zip(strata) {
            p.push(lo + (hi - lo) * (s as f64 + rng.unit()) / n as f64);
        }
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<SweepSpec, SpecError> {
        SweepSpec::parse(text, "s.toml", Path::new("/base"))
    }

    #[test]
    fn a_grid_is_every_combination_last_key_fastest() {
        let s = parse(
            "scenarios = [\"engine-drive\", \"synergy\"]\n[grid]\n\"vehicle.mass_kg\" = [1100, 1200]\n\"psd.ring_to_sun_ratio\" = [2.0, 2.5, 3.0]\n",
        )
        .unwrap();
        assert_eq!(s.keys, ["psd.ring_to_sun_ratio", "vehicle.mass_kg"]);
        assert_eq!(s.points.len(), 6);
        assert_eq!(s.points[0], [2.0, 1100.0]);
        assert_eq!(s.points[1], [2.0, 1200.0]);
        assert_eq!(s.points[5], [3.0, 1200.0]);
        let runs = s.runs();
        assert_eq!(runs.len(), 12);
        assert_eq!(runs[6].scenario, "synergy");
        assert!(runs[1].sets.contains(&("vehicle.mass_kg".to_string(), "1200".to_string())));
        let keys: std::collections::HashSet<String> = runs.iter().map(|r| r.key()).collect();
        assert_eq!(keys.len(), 12, "every run has its own key");
    }

    #[test]
    fn a_latin_hypercube_uses_each_stratum_once_and_repeats_with_its_seed() {
        let text = "scenarios = [\"recharge\"]\n[lhs]\nsamples = 10\nseed = 7\nranges = { \"vehicle.mass_kg\" = [1000, 2000], \"scenario.initial_soc_pct\" = [20, 80] }\n";
        let s = parse(text).unwrap();
        assert_eq!(s.points.len(), 10);
        for (d, [lo, hi]) in [[20.0, 80.0], [1000.0, 2000.0]].iter().enumerate() {
            let mut strata: Vec<usize> =
                s.points.iter().map(|p| ((p[d] - lo) / (hi - lo) * 10.0).floor() as usize).collect();
            strata.sort();
            assert_eq!(strata, (0..10).collect::<Vec<_>>(), "dimension {d}");
        }
        assert_eq!(parse(text).unwrap(), s);
        let other = parse(&text.replace("seed = 7", "seed = 8")).unwrap();
        assert_ne!(other.points, s.points);
    }

    #[test]
    fn bad_sweeps_are_refused_naming_what_is_wrong() {
        let cases = [
            ("scenarios = []", "at least one scenario"),
            ("scenarios = [\"recharge\"]\n[grid]\n\"vehicle.mas_kg\" = [1]", "vehicle.mas_kg: no such key"),
            ("scenarios = [\"recharge\"]\n[grid]\n\"calibration.nope\" = [1]", "calibration.nope: no such key"),
            ("scenarios = [\"recharge\"]\n[grid]\n\"vehicle.mass_kg\" = []", "grid.vehicle.mass_kg: no values"),
            ("scenarios = [\"recharge\"]\n[grid]\n\"vehicle.mass_kg\" = [nan]", "not a finite number"),
            ("scenarios = [\"recharge\"]\n[lhs]\nsamples = 3\nranges = { \"vehicle.mass_kg\" = [2, 1] }", "low < high"),
            (
                "scenarios = [\"recharge\"]\n[lhs]\nsamples = 0\nranges = { \"vehicle.mass_kg\" = [1, 2] }",
                "lhs.samples",
            ),
            (
                "scenarios = [\"recharge\"]\n[grid]\n\"vehicle.mass_kg\" = [1]\n[lhs]\nsamples = 1\nranges = {}",
                "not both",
            ),
            (
                "scenarios = [\"recharge\"]\n[set]\n\"vehicle.mass_kg\" = 1\n[grid]\n\"vehicle.mass_kg\" = [1]",
                "both fixed",
            ),
            ("scenarios = [\"recharge\"]\nspeed = 3", "unknown field"),
            ("scenarios = [\"recharge\"]\nstep_ms = 3", "plant step 3 ms"),
            (
                "scenarios = [\"recharge\"]\n[grid]\n\"vehicle.mass_kg\" = [1,2,3,4,5,6,7,8,9,10,11]\n\"vehicle.drag_coefficient\" = [1,2,3,4,5,6,7,8,9,10,11]\n\"psd.ring_to_sun_ratio\" = [1,2,3,4,5,6,7,8,9,10,11]\n\"scenario.grade_pct\" = [1,2,3,4,5,6,7,8,9,10,11]\n\"scenario.wind_speed_mps\" = [1,2,3,4,5,6,7,8,9,10,11]\n\"scenario.initial_soc_pct\" = [1,2,3,4,5,6,7,8,9,10,11]",
                "more than 1000000 runs",
            ),
        ];
        for (text, needle) in cases {
            let e =
                parse(text).map(|s| format!("accepted, {} points", s.points.len())).unwrap_or_else(|e| e.to_string());
            assert!(e.starts_with("s.toml: ") && e.contains(needle), "{text:?} gave {e:?}, not {needle:?}");
        }
    }

    #[test]
    fn the_step_goes_to_every_run() {
        let s = parse("step_ms = 1\nscenarios = [\"recharge\", \"udds\"]\n[grid]\n\"vehicle.mass_kg\" = [1100, 1200]")
            .unwrap();
        assert!(s.runs().iter().all(|r| r.step_ms == Some(1)) && s.runs().len() == 4);
        assert!(parse("scenarios = [\"recharge\"]").unwrap().runs().iter().all(|r| r.step_ms.is_none()));
    }

    #[test]
    fn the_vehicle_file_is_found_beside_the_sweep() {
        let s = parse("scenarios = [\"recharge\"]\nvehicle = \"car.toml\"").unwrap();
        assert_eq!(s.vehicle.as_deref(), Some(Path::new("/base/car.toml")));
        assert_eq!(s.points, vec![Vec::<f64>::new()], "no grid: one run per scenario");
    }
}
