//! One run of a sweep: a scenario, a vehicle and `--set` overrides; its
//! key; its summary row.
use std::path::PathBuf;

use hev_ecu::Calibration;
use hev_plant::VehicleParams;
use hev_plant::runs::summarise;
use hev_sim::Scenario;
use hev_sim::closed_loop::{self, ClosedLoop};
use hev_sim::cycle_results::{self, MODES, Powertrain};
use hev_sim::results::FuelBasis;
use serde::{Deserialize, Serialize};

/// The scenario fields a `scenario.<field>` key may set.
pub const SCENARIO_KEYS: [&str; 4] = ["initial_soc_pct", "duration_s", "grade_pct", "wind_speed_mps"];

/// One run: what [`run_one`] needs, and what its key is made of.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunSpec {
    /// A built-in scenario or a scenario or cycle file.
    pub scenario: String,
    /// The vehicle file (None: the paper's).
    pub vehicle: Option<PathBuf>,
    /// Overrides, `(key, value)`, applied in order.
    pub sets: Vec<(String, String)>,
    /// The swept keys' values (the table's parameter columns); also in `sets`.
    #[serde(default)]
    pub swept: Vec<(String, f64)>,
    /// The plant's step, ms (one of `hev_sim::step::VALIDATED_STEPS_MS`).
    /// None: `hev_sim::step::FAST_STEP_MS`, unless `sets` set
    /// `solver.step_s` (then that).
    #[serde(default)]
    pub step_ms: Option<u64>,
}

/// The summary figures of a row, in column order. Each is `None` where it
/// does not apply (km/L without distance, tracking without a cycle) or
/// where the run failed.
pub const METRICS: [&str; 35] = [
    "fuel_used_g",
    "distance_m",
    "km_per_l",
    "l_per_100km",
    "corrected_fuel_g",
    "corrected_km_per_l",
    "corrected_l_per_100km",
    "fuel_consumption_g_per_kwh",
    "soc_start_pct",
    "soc_end_pct",
    "battery_net_kwh",
    "final_vehicle_speed_kph",
    "settled_engine_speed_rpm",
    "settled_mg_speed_rpm",
    "settled_carrier_speed_rpm",
    "energy_residual_rel",
    "share_engine_stop",
    "share_charging",
    "share_ice_only",
    "share_synergy",
    "mode_switches",
    "tracking_violations",
    "tracking_violation_s",
    "max_speed_error_mps",
    "frames",
    "dtc_count",
    "peak_jerk_mps3",
    "peak_jerk_1s_mps3",
    "over_comfort_s",
    "reverse_s",
    "min_speed_kph",
    "mode_changes_per_km",
    "band_applications_per_km",
    "max_slip_rpm",
    "band_friction_kj",
];

/// A run's summary: one row of a sweep's table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// [`RunSpec::key`].
    pub key: String,
    /// The scenario.
    pub scenario: String,
    /// The swept keys' values.
    pub swept: Vec<(String, f64)>,
    /// Why the run failed (None: it ran).
    pub error: Option<String>,
    /// [`METRICS`], in order.
    pub metrics: Vec<Option<f64>>,
    /// The modes in order, "STARTUP > CHARGING > …".
    pub mode_sequence: Option<String>,
}

/// Why a run could not be made; the message names the key, file or time.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// A key or a value that the vehicle, calibration or scenario refuses.
    #[error("{0}")]
    Parameter(String),
    /// The scenario or its cycle did not load.
    #[error("{0}")]
    Scenario(String),
    /// The simulation refused a step (a NaN, a diverging state).
    #[error("{0}")]
    Simulation(String),
}

/// A value as `--set` takes it: integers without a point (so that integer
/// keys accept them), others in Rust's shortest round-trip form.
pub fn format_value(x: f64) -> String {
    if x.fract() == 0.0 && x.abs() < 9.0e15 { format!("{}", x as i64) } else { format!("{x:?}") }
}

/// Whether `key` names something a run can set.
pub fn key_exists(key: &str) -> bool {
    if let Some(field) = key.strip_prefix("scenario.") {
        return SCENARIO_KEYS.contains(&field);
    }
    let (doc, path) = match key.strip_prefix("calibration.") {
        Some(field) => (toml::Value::try_from(Calibration::default()), field),
        None => (toml::Value::try_from(VehicleParams::paper()), key),
    };
    let Ok(mut node) = doc else { return false };
    for part in path.split('.') {
        match node.get(part) {
            Some(n) => node = n.clone(),
            None => return false,
        }
    }
    !node.is_table()
}

/// FNV-1a, 64 bits: a fixed hash, the same on every machine and version.
fn fnv1a(bytes: &[u8], mut h: u64) -> u64 {
    for b in bytes {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
    }
    h
}

/// [`RunSpec`]'s overrides by what they set.
type SplitSets<'a> = (Vec<String>, Vec<(&'a str, &'a str)>, Vec<(&'a str, &'a str)>);

impl RunSpec {
    /// A run of `scenario` with `sets`.
    pub fn new(scenario: &str, vehicle: Option<PathBuf>, sets: Vec<(String, String)>) -> Self {
        RunSpec { scenario: scenario.to_string(), vehicle, sets, swept: Vec::new(), step_ms: None }
    }

    /// The run's key: a hash of the scenario, the vehicle file's contents
    /// (not its path), the plant's step and the overrides sorted by key, as
    /// 16 hex digits. Equal parameters give equal keys, on any machine.
    /// (Version 2: the step is in it, and a run without one takes the fast
    /// step, #33.)
    pub fn key(&self) -> String {
        let mut h = fnv1a(b"hevrig-run-2\n", 0xCBF2_9CE4_8422_2325);
        h = fnv1a(self.step_ms.map_or_else(|| "step=default\n".to_string(), |ms| format!("step={ms}\n")).as_bytes(), h);
        h = fnv1a(self.scenario.as_bytes(), h);
        h = fnv1a(b"\nvehicle=", h);
        match &self.vehicle {
            Some(p) => match std::fs::read(p) {
                Ok(bytes) => h = fnv1a(&bytes, h),
                // An unreadable file: the run's row will say so; key by path.
                Err(_) => h = fnv1a(p.to_string_lossy().as_bytes(), h),
            },
            None => h = fnv1a(b"<paper>", h),
        }
        let mut sets = self.sets.clone();
        sets.sort();
        for (k, v) in sets {
            h = fnv1a(format!("\n{k}={v}").as_bytes(), h);
        }
        format!("{h:016x}")
    }

    /// The overrides split: vehicle (`key=value` for `--set`), calibration
    /// and scenario (`(field, value)`).
    fn split_sets(&self) -> SplitSets<'_> {
        let mut vehicle = Vec::new();
        let mut cal = Vec::new();
        let mut sc = Vec::new();
        for (k, v) in &self.sets {
            if let Some(f) = k.strip_prefix("calibration.") {
                cal.push((f, v.as_str()));
            } else if let Some(f) = k.strip_prefix("scenario.") {
                sc.push((f, v.as_str()));
            } else {
                vehicle.push(format!("{k}={v}"));
            }
        }
        (vehicle, cal, sc)
    }

    /// The vehicle, calibration and scenario this run uses, overrides applied
    /// and checked.
    pub fn prepare(&self) -> Result<(VehicleParams, Calibration, Scenario), RunError> {
        let (vehicle_sets, cal_sets, sc_sets) = self.split_sets();
        let params = hev_plant::load::load_vehicle(self.vehicle.as_deref(), &vehicle_sets)
            .map_err(|e| RunError::Parameter(e.to_string()))?;
        let params = hev_sim::step::choose(&params, self.step_ms, &vehicle_sets)
            .map_err(|e| RunError::Parameter(e.to_string()))?;
        let mut sc = Scenario::load(&self.scenario).map_err(|e| RunError::Scenario(e.to_string()))?;
        for (field, v) in sc_sets {
            let x: f64 = v
                .trim()
                .parse()
                .map_err(|_| RunError::Parameter(format!("scenario.{field}: {v:?} is not a number")))?;
            match field {
                "initial_soc_pct" => sc.initial_soc_pct = x,
                "duration_s" => sc.duration_s = x,
                "grade_pct" => sc.grade_pct = x,
                "wind_speed_mps" => sc.wind_speed_mps = x,
                _ => return Err(RunError::Parameter(format!("scenario.{field}: no such key"))),
            }
        }
        sc.check(&format!("{} (with scenario.* overrides)", self.scenario))
            .map_err(|e| RunError::Parameter(e.to_string()))?;
        let cal = calibration_with(&cal_sets)?;
        Ok((params, cal, sc))
    }
}

/// The default calibration with `calibration.<field>` overrides, refused
/// unless plausible (as the ECU refuses a stored one).
fn calibration_with(sets: &[(&str, &str)]) -> Result<Calibration, RunError> {
    if sets.is_empty() {
        return Ok(Calibration::default());
    }
    let mut doc = toml::Value::try_from(Calibration::default()).map_err(|e| RunError::Parameter(e.to_string()))?;
    let Some(table) = doc.as_table_mut() else {
        return Err(RunError::Parameter("calibration: not a table".into()));
    };
    for (field, v) in sets {
        // a group's field by its path (`ecms.equivalence_factor`)
        let no_key = || RunError::Parameter(format!("calibration.{field}: no such key"));
        let (groups, leaf) = match field.rsplit_once('.') {
            Some((g, leaf)) => (g.split('.').collect::<Vec<_>>(), leaf),
            None => (Vec::new(), *field),
        };
        let mut table = &mut *table;
        for g in groups {
            table = table.get_mut(g).and_then(|t| t.as_table_mut()).ok_or_else(no_key)?;
        }
        let old = table.get(leaf).filter(|v| !v.is_table()).ok_or_else(no_key)?;
        let value = match old {
            toml::Value::Float(_) => v.trim().parse::<f64>().map(toml::Value::Float).ok(),
            toml::Value::Integer(_) => v.trim().parse::<i64>().map(toml::Value::Integer).ok(),
            toml::Value::String(_) => Some(toml::Value::String(v.trim().to_string())),
            toml::Value::Boolean(_) => v.trim().parse::<bool>().map(toml::Value::Boolean).ok(),
            _ => None,
        }
        .ok_or_else(|| RunError::Parameter(format!("calibration.{field}: {v:?} is not a {}", old.type_str())))?;
        table.insert(leaf.to_string(), value);
    }
    let cal: Calibration =
        doc.try_into().map_err(|e: toml::de::Error| RunError::Parameter(format!("calibration: {}", e.message())))?;
    if !cal.is_plausible() {
        return Err(RunError::Parameter(format!(
            "calibration: {} is not plausible (the ECU would refuse it)",
            sets.iter().map(|(k, v)| format!("{k}={v}")).collect::<Vec<_>>().join(", ")
        )));
    }
    Ok(cal)
}

/// A finished run: the closed loop and its summary figures ([`METRICS`]).
pub struct Outcome {
    /// The run.
    pub closed_loop: ClosedLoop,
    /// [`METRICS`], in order.
    pub metrics: Vec<Option<f64>>,
    /// The modes in order.
    pub mode_sequence: String,
}

/// Makes one run.
pub fn run_one(spec: &RunSpec) -> Result<Outcome, RunError> {
    let (params, cal, sc) = spec.prepare()?;
    // the vehicle is the run's own (a sweep varies it): its fuel basis too
    let basis = FuelBasis::of(&params).map_err(|e| RunError::Simulation(e.to_string()))?;
    let r =
        closed_loop::run_with(&sc, &params, cal, None, false, None).map_err(|e| RunError::Simulation(e.to_string()))?;
    let s = summarise(&r.result);
    let e = &params.engine;
    let c = basis.correct(&s);
    let per_100km =
        |fuel_g: f64| (s.distance_m > 1.0).then(|| fuel_g / e.fuel_density_g_per_l / (s.distance_m / 100_000.0));
    let (share, switches) = cycle_results::mode_share_and_switches(&r.modes);
    let share_of = |m: hev_ecu::Mode| MODES.iter().position(|x| *x == m).map(|i| share[i]);
    let judged = sc.speed_trace.as_ref().map(|cycle| {
        let p = if sc.mode_request == "AUTO" { Powertrain::Hybrid } else { Powertrain::Conventional };
        cycle_results::judge(cycle, p, &r, &basis)
    });
    let tracking = judged.as_ref().map(|j| j.tracking);
    let d = judged.map_or_else(|| hev_sim::drivability::assess(&r.result.samples, &r.modes), |j| j.drivability);
    let km_per_l = if s.rolled_back { None } else { s.mileage_km_per_l };
    let metrics = vec![
        Some(s.fuel_used_g),
        Some(s.distance_m),
        km_per_l,
        per_100km(s.fuel_used_g),
        Some(c.corrected_fuel_g),
        c.mileage_km_per_l,
        per_100km(c.corrected_fuel_g),
        s.fuel_consumption_g_per_kwh,
        Some(s.soc_start_pct),
        Some(s.soc_end_pct),
        Some(s.battery_net_kwh),
        Some(s.final_vehicle_speed_kph),
        Some(s.settled_engine_speed_rpm),
        Some(s.settled_mg_speed_rpm),
        Some(s.settled_carrier_speed_rpm),
        Some(s.energy_residual_rel),
        share_of(hev_ecu::Mode::EngineStop),
        share_of(hev_ecu::Mode::Charging),
        share_of(hev_ecu::Mode::IceOnly),
        share_of(hev_ecu::Mode::Synergy),
        Some(f64::from(switches)),
        tracking.map(|t| f64::from(t.violations)),
        tracking.map(|t| t.violation_s),
        tracking.map(|t| t.max_abs_error_mps),
        Some(r.frames as f64),
        Some(r.ecu.faults().records.len() as f64),
        Some(d.peak_jerk_mps3),
        Some(d.peak_jerk_1s_mps3),
        Some(d.over_comfort_s),
        Some(d.reverse_s),
        Some(d.min_speed_kph),
        Some(d.mode_changes_per_km),
        Some(d.band_applications_per_km),
        Some(d.max_slip_rpm()),
        Some(d.band_friction_energy_j() / 1000.0),
    ];
    debug_assert_eq!(metrics.len(), METRICS.len());
    let mut seq: Vec<&str> = Vec::new();
    for m in &r.modes {
        if seq.last() != Some(&m.name()) {
            seq.push(m.name());
        }
    }
    let mode_sequence = seq.join(" > ");
    Ok(Outcome { closed_loop: r, metrics, mode_sequence })
}

/// The row of one run: its figures, or its error (a panic included, so that
/// one run cannot end a sweep).
pub fn row(spec: &RunSpec, columns: &[String]) -> Row {
    let swept = columns
        .iter()
        .map(|c| (c.clone(), spec.swept.iter().find(|(k, _)| k == c).map_or(f64::NAN, |(_, v)| *v)))
        .collect();
    let result = std::panic::catch_unwind(|| run_one(spec)).unwrap_or_else(|p| {
        let why = p
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| p.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "a panic".into());
        Err(RunError::Simulation(format!("the run panicked: {why}")))
    });
    let (error, metrics, mode_sequence) = match result {
        Ok(o) => (None, o.metrics, Some(o.mode_sequence)),
        Err(e) => (Some(e.to_string()), vec![None; METRICS.len()], None),
    };
    Row { key: spec.key(), scenario: spec.scenario.clone(), swept, error, metrics, mode_sequence }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(sets: &[(&str, &str)]) -> RunSpec {
        RunSpec::new("recharge", None, sets.iter().map(|(k, v)| (k.to_string(), v.to_string())).collect())
    }

    #[test]
    fn keys_depend_on_the_parameters_not_their_order() {
        let a = spec(&[("vehicle.mass_kg", "1300"), ("scenario.duration_s", "1")]);
        let b = spec(&[("scenario.duration_s", "1"), ("vehicle.mass_kg", "1300")]);
        assert_eq!(a.key(), b.key());
        assert_ne!(a.key(), spec(&[("vehicle.mass_kg", "1301"), ("scenario.duration_s", "1")]).key());
        assert_ne!(a.key(), RunSpec { scenario: "synergy".into(), ..a.clone() }.key());
        assert_ne!(a.key(), RunSpec { step_ms: Some(1), ..a.clone() }.key());
        assert_ne!(a.key(), RunSpec { step_ms: Some(10), ..a.clone() }.key());
        assert_eq!(a.key().len(), 16);
    }

    #[test]
    fn values_are_written_as_set_takes_them() {
        assert_eq!(format_value(1200.0), "1200");
        assert_eq!(format_value(2.5), "2.5");
        assert_eq!(format_value(0.1 + 0.2), "0.30000000000000004");
        assert_eq!(format_value(-3.0), "-3");
    }

    #[test]
    fn known_and_unknown_keys() {
        for k in [
            "vehicle.mass_kg",
            "psd.ring_to_sun_ratio",
            "calibration.soc_target_pct",
            "calibration.ecms.equivalence_factor",
            "scenario.duration_s",
        ] {
            assert!(key_exists(k), "{k}");
        }
        for k in ["vehicle", "vehicle.mass", "calibration.x", "calibration.ecms", "scenario.name", "engine", "mass_kg"]
        {
            assert!(!key_exists(k), "{k}");
        }
    }

    #[test]
    fn a_group_of_the_calibration_is_set_by_its_path() {
        let cal = calibration_with(&[("ecms.equivalence_factor", "4"), ("soc_target_pct", "60")]).unwrap();
        assert_eq!((cal.ecms.equivalence_factor, cal.soc_target_pct), (4.0, 60.0));
        assert_eq!(cal.ecms.charge_fuel_kw, Calibration::default().ecms.charge_fuel_kw);
        for bad in ["ecms", "ecms.nope", "nope.equivalence_factor"] {
            let e = calibration_with(&[(bad, "1")]).unwrap_err().to_string();
            assert!(e.contains(&format!("calibration.{bad}: no such key")), "{e}");
        }
    }

    #[test]
    fn a_short_run_has_its_figures_and_a_bad_value_its_error() {
        let columns = ["vehicle.mass_kg".to_string()];
        let mut ok = spec(&[("scenario.duration_s", "0.5"), ("vehicle.mass_kg", "1300")]);
        ok.swept = vec![("vehicle.mass_kg".into(), 1300.0)];
        let r = row(&ok, &columns);
        assert_eq!(r.error, None);
        assert_eq!(r.swept, [("vehicle.mass_kg".to_string(), 1300.0)]);
        let m = |name: &str| r.metrics[METRICS.iter().position(|x| *x == name).unwrap()];
        assert!(m("fuel_used_g").unwrap() > 0.0);
        assert_eq!(m("tracking_violations"), None, "no cycle, no tracking");
        let (params, _, sc) = ok.prepare().unwrap();
        assert_eq!((params.vehicle.mass_kg, sc.duration_s), (1300.0, 0.5), "the overrides are applied");
        assert_eq!(params.solver.step_s, 0.01, "the fast step by default");
        let plain = closed_loop::run(&sc, &params, None, false).unwrap();
        assert_eq!(m("frames").unwrap(), plain.frames as f64);
        assert_eq!(m("fuel_used_g").unwrap(), summarise(&plain.result).fuel_used_g);
        let bad = row(&spec(&[("vehicle.mass_kg", "-5")]), &columns);
        assert!(bad.error.as_deref().unwrap().contains("mass_kg"), "{:?}", bad.error);
        assert!(bad.metrics.iter().all(Option::is_none));
        let cal = row(&spec(&[("calibration.soc_target_pct", "abc")]), &columns);
        assert!(cal.error.as_deref().unwrap().contains("calibration.soc_target_pct"), "{:?}", cal.error);
        let soc = row(&spec(&[("scenario.initial_soc_pct", "120")]), &columns);
        assert!(soc.error.as_deref().unwrap().contains("initial_soc_pct"), "{:?}", soc.error);
        let step = row(&RunSpec { step_ms: Some(3), ..ok.clone() }, &columns);
        assert!(step.error.as_deref().unwrap().contains("plant step 3 ms"), "{:?}", step.error);
    }

    #[test]
    fn the_step_is_the_fast_one_the_asked_one_or_the_sets_one() {
        let step = |r: &RunSpec| r.prepare().unwrap().0.solver.step_s;
        assert_eq!(step(&spec(&[])), 0.01);
        assert_eq!(step(&RunSpec { step_ms: Some(1), ..spec(&[]) }), 0.001);
        assert_eq!(step(&spec(&[("solver.step_s", "0.002")])), 0.002);
        let twice = RunSpec { step_ms: Some(5), ..spec(&[("solver.step_s", "0.002")]) };
        assert!(twice.prepare().is_err());
    }
}
