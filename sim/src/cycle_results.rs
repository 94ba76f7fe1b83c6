//! Fuel economy on drive cycles: the hybrid (ECU in AUTO) and the same car
//! as a conventional one (ICE only requested, the MG grounded and held with
//! the sun: its mass and the battery's stay on board), each cycle closed
//! loop, with the EPA's tracking tolerance, SAE J1711's charge-balance
//! correction and the EPA's combined figure.
use std::fmt::Write as _;

use hev_ecu::Mode;
use hev_plant::VehicleParams;
use hev_plant::runs::{FuelCorrection, Summary, summarise};

use crate::SimError;
use crate::closed_loop::{self, ClosedLoop};
use crate::cycle::{Cycle, Tracking};
use crate::drivability::{self, Drivability};
use crate::results::FuelBasis;
use crate::scenario::Scenario;

/// Which car drives the cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Powertrain {
    /// The ECU in AUTO (charge-sustaining, engine stop at a standstill).
    Hybrid,
    /// The ECU in AUTO with the ECMS strategy (`Calibration::strategy`).
    HybridEcms,
    /// The driver requests ICE only throughout: an automatic car with a
    /// torque converter and one gear (the sun band held), the engine idling
    /// at every stop.
    Conventional,
}

impl Powertrain {
    /// Its name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Powertrain::Hybrid => "hybrid",
            Powertrain::HybridEcms => "hybrid-ecms",
            Powertrain::Conventional => "conventional",
        }
    }
}

impl Powertrain {
    /// The three, in table order.
    pub const ALL: [Powertrain; 3] = [Powertrain::Hybrid, Powertrain::HybridEcms, Powertrain::Conventional];

    /// The ECU's calibration for it.
    pub fn calibration(self) -> hev_ecu::Calibration {
        let mut c = hev_ecu::Calibration::default();
        if self == Powertrain::HybridEcms {
            c.strategy = hev_ecu::Strategy::Ecms;
        }
        c
    }
}

/// The modes a result counts its time in, in table order.
pub const MODES: [Mode; 6] =
    [Mode::EngineStop, Mode::Charging, Mode::IceOnly, Mode::Synergy, Mode::Startup, Mode::Safe];

/// One car on one cycle.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct CycleResult {
    /// The cycle's name.
    pub cycle: String,
    /// Which car.
    pub powertrain: Powertrain,
    /// Raw figures (fuel, distance, SOC, battery energy).
    pub summary: Summary,
    /// The fuel corrected for the net battery energy (SAE J1711).
    pub corrected: FuelCorrection,
    /// Against the EPA's tolerance.
    pub tracking: Tracking,
    /// Share of the time in each of [`MODES`] (other modes: the rest).
    pub mode_share: [f64; MODES.len()],
    /// Mode changes after the start-up.
    pub mode_switches: u32,
    /// How the car feels: jerk, reverse motion, band applications.
    pub drivability: Drivability,
    /// Fuel density used for litres.
    pub fuel_density_g_per_l: f64,
}

impl CycleResult {
    /// Raw L/100 km (None without distance).
    pub fn l_per_100km(&self) -> Option<f64> {
        per_100km(self.summary.fuel_used_g, self.summary.distance_m, self.fuel_density_g_per_l)
    }

    /// L/100 km corrected for the charge balance.
    pub fn corrected_l_per_100km(&self) -> Option<f64> {
        per_100km(self.corrected.corrected_fuel_g, self.summary.distance_m, self.fuel_density_g_per_l)
    }
}

fn per_100km(fuel_g: f64, distance_m: f64, density: f64) -> Option<f64> {
    (distance_m > 1.0).then(|| fuel_g / density / (distance_m / 100_000.0))
}

/// The EPA's combined figure: 55 % city, 45 % highway, on fuel per
/// distance (a harmonic mean of km/L). Returns L/100 km.
pub fn epa_combined_l_per_100km(city_l_per_100km: f64, highway_l_per_100km: f64) -> f64 {
    0.55 * city_l_per_100km + 0.45 * highway_l_per_100km
}

/// A scenario that drives `cycle` with `powertrain` from `initial_soc_pct`.
pub fn scenario(cycle: &Cycle, powertrain: Powertrain, initial_soc_pct: f64) -> Scenario {
    let mut sc = Scenario::following(cycle.clone(), initial_soc_pct);
    if powertrain == Powertrain::Conventional {
        sc.mode_request = "ICE_ONLY".into();
    }
    sc
}

/// Runs one car on one cycle (a scenario from [`scenario`], or one with its
/// own grade, wind or SOC) closed loop, and judges it.
pub fn run(
    sc: &Scenario,
    powertrain: Powertrain,
    params: &VehicleParams,
    basis: &FuelBasis,
) -> Result<(CycleResult, ClosedLoop), SimError> {
    run_calibrated(sc, powertrain, powertrain.calibration(), params, basis)
}

/// As [`run`], with the ECU flashed with `cal` (a tuned ECMS, a new
/// target SOC).
pub fn run_calibrated(
    sc: &Scenario,
    powertrain: Powertrain,
    cal: hev_ecu::Calibration,
    params: &VehicleParams,
    basis: &FuelBasis,
) -> Result<(CycleResult, ClosedLoop), SimError> {
    let cycle = sc.speed_trace.as_ref().ok_or_else(|| SimError::NoCycle { scenario: sc.name.clone() })?;
    let r = closed_loop::run_with(sc, params, cal, None, false, None)?;
    let res = judge(cycle, powertrain, &r, basis);
    Ok((res, r))
}

/// The figures of a finished cycle run.
pub fn judge(cycle: &Cycle, powertrain: Powertrain, r: &ClosedLoop, basis: &FuelBasis) -> CycleResult {
    let samples = &r.result.samples;
    let times: Vec<f64> = samples.iter().map(|s| s.time_s).collect();
    let speeds: Vec<f64> = samples.iter().map(|s| s.vehicle_speed_kph / 3.6).collect();
    let tracking = cycle.tracking(&times, &speeds);
    let summary = summarise(&r.result);
    let corrected = basis.correct(&summary);
    let (mode_share, switches) = mode_share_and_switches(&r.modes);
    CycleResult {
        cycle: cycle.name.clone(),
        powertrain,
        summary,
        corrected,
        tracking,
        mode_share,
        mode_switches: switches,
        drivability: drivability::assess(samples, &r.modes),
        fuel_density_g_per_l: basis.fuel_density_g_per_l,
    }
}

/// The share of the samples in each of [`MODES`], and the number of mode
/// changes after the start-up.
pub fn mode_share_and_switches(modes: &[Mode]) -> ([f64; MODES.len()], u32) {
    let mut mode_share = [0.0; MODES.len()];
    let mut switches = 0u32;
    for (k, m) in modes.iter().enumerate() {
        if let Some(i) = MODES.iter().position(|x| x == m) {
            mode_share[i] += 1.0 / modes.len() as f64;
        }
        if k > 0 && modes[k - 1] != *m && modes[k - 1] != Mode::Startup {
            switches += 1;
        }
    }
    (mode_share, switches)
}

/// The CSV's header: one row per car and cycle, then the combined rows.
pub const CSV_HEADER: &str = "cycle,powertrain,fuel_g,distance_km,km_per_l,l_per_100km,soc_start_pct,soc_end_pct,\
battery_net_kj,j1711,corrected_fuel_g,corrected_km_per_l,corrected_l_per_100km,\
share_engine_stop,share_charging,share_ice_only,share_synergy,mode_switches,\
tracking_violations,tracking_violation_s,max_speed_error_mps,\
peak_jerk_mps3,peak_jerk_time_s,peak_jerk_1s_mps3,over_comfort_s,reverse_s,min_speed_kph,\
mode_changes_per_km,band_applications_per_km,max_slip_rpm,band_friction_kj";

fn opt(v: Option<f64>, p: usize) -> String {
    v.map(|x| format!("{x:.p$}")).unwrap_or_default()
}

/// The results as CSV, with the EPA combined rows (per powertrain that ran
/// both `udds` and `hwfet`).
pub fn to_csv(results: &[CycleResult]) -> String {
    let mut s = String::from(CSV_HEADER);
    s.push('\n');
    for r in results {
        let m = &r.summary;
        let _ = writeln!(
            s,
            "{},{},{:.2},{:.3},{},{},{:.2},{:.2},{:.1},{},{:.2},{},{},{:.4},{:.4},{:.4},{:.4},{},{},{:.2},{:.3},{:.2},{:.2},{:.2},{:.2},{:.3},{:.3},{:.3},{:.3},{:.0},{:.3}",
            r.cycle,
            r.powertrain.name(),
            m.fuel_used_g,
            m.distance_m / 1000.0,
            opt(m.mileage_km_per_l, 3),
            opt(r.l_per_100km(), 3),
            m.soc_start_pct,
            m.soc_end_pct,
            m.battery_net_kwh * 3600.0,
            j1711(&r.corrected),
            r.corrected.corrected_fuel_g,
            opt(r.corrected.mileage_km_per_l, 3),
            opt(r.corrected_l_per_100km(), 3),
            r.mode_share[0],
            r.mode_share[1],
            r.mode_share[2],
            r.mode_share[3],
            r.mode_switches,
            r.tracking.violations,
            r.tracking.violation_s,
            r.tracking.max_abs_error_mps,
            r.drivability.peak_jerk_mps3,
            r.drivability.peak_jerk_time_s,
            r.drivability.peak_jerk_1s_mps3,
            r.drivability.over_comfort_s,
            r.drivability.reverse_s,
            r.drivability.min_speed_kph,
            r.drivability.mode_changes_per_km,
            r.drivability.band_applications_per_km,
            r.drivability.max_slip_rpm(),
            r.drivability.band_friction_energy_j() / 1000.0
        );
    }
    for (p, l) in combined(results) {
        let _ = writeln!(
            s,
            "epa-combined,{},,,{:.3},{:.3},,,,,,{:.3},{:.3},,,,,,,,,,,,,,,,,,",
            p.name(),
            100.0 / l.0,
            l.0,
            100.0 / l.1,
            l.1
        );
    }
    s
}

fn j1711(c: &FuelCorrection) -> &'static str {
    match c.method {
        hev_plant::runs::CorrectionMethod::WithinTolerance => "within 1 %",
        hev_plant::runs::CorrectionMethod::Equivalent { .. } => "corrected",
        hev_plant::runs::CorrectionMethod::NotPossible => "not possible",
    }
}

/// EPA combined L/100 km (raw, corrected) per powertrain that has both a
/// `udds` and a `hwfet` result.
pub fn combined(results: &[CycleResult]) -> Vec<(Powertrain, (f64, f64))> {
    let mut out = Vec::new();
    for p in Powertrain::ALL {
        let find = |c: &str| results.iter().find(|r| r.powertrain == p && r.cycle == c);
        let Some((city, hwy)) = find("udds").zip(find("hwfet")) else { continue };
        if let (Some(a), Some(b), Some(ca), Some(cb)) =
            (city.l_per_100km(), hwy.l_per_100km(), city.corrected_l_per_100km(), hwy.corrected_l_per_100km())
        {
            out.push((p, (epa_combined_l_per_100km(a, b), epa_combined_l_per_100km(ca, cb))));
        }
    }
    out
}

/// The results as a table for a terminal, with the combined figures and
/// the hybrid's benefit over the conventional car.
pub fn to_table(results: &[CycleResult]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<8} {:<12} {:>8} {:>7} {:>6} {:>7} {:>11} {:>8} {:>7} {:>7}  {:<36} {:>5} {:>12}",
        "cycle",
        "car",
        "fuel g",
        "km",
        "km/L",
        "L/100",
        "SOC %",
        "batt kJ",
        "km/L*",
        "L/100*",
        "time share: stop/chg/ice/syn %",
        "switch",
        "EPA tol.",
    );
    for r in results {
        let m = &r.summary;
        let sh = |i: usize| format!("{:.0}", 100.0 * r.mode_share[i]);
        let _ = writeln!(
            s,
            "{:<8} {:<12} {:>8.1} {:>7.2} {:>6} {:>7} {:>5.1}->{:<5.1} {:>8.0} {:>7} {:>7}  {:<36} {:>5} {:>3} / {:>5.1} s",
            r.cycle,
            r.powertrain.name(),
            m.fuel_used_g,
            m.distance_m / 1000.0,
            opt(m.mileage_km_per_l, 2),
            opt(r.l_per_100km(), 2),
            m.soc_start_pct,
            m.soc_end_pct,
            m.battery_net_kwh * 3600.0,
            opt(r.corrected.mileage_km_per_l, 2),
            opt(r.corrected_l_per_100km(), 2),
            format!("{}/{}/{}/{}", sh(0), sh(1), sh(2), sh(3)),
            r.mode_switches,
            r.tracking.violations,
            r.tracking.violation_s,
        );
    }
    let comb = combined(results);
    for (p, (raw, cor)) in &comb {
        let _ = writeln!(
            s,
            "EPA combined (55 % city, 45 % highway), {}: {:.2} L/100 km = {:.2} km/L raw, {:.2} L/100 km = {:.2} km/L corrected",
            p.name(),
            raw,
            100.0 / raw,
            cor,
            100.0 / cor
        );
    }
    if let Some(c) = comb.iter().find(|(p, _)| *p == Powertrain::Conventional) {
        for h in comb.iter().filter(|(p, _)| *p != Powertrain::Conventional) {
            let _ = writeln!(
                s,
                "the {} car uses {:.1} % less fuel than the conventional car, combined and corrected",
                h.0.name(),
                100.0 * (1.0 - h.1.1 / c.1.1)
            );
        }
    }
    let _ = writeln!(
        s,
        "* corrected for the battery's net energy (SAE J1711). EPA tol.: times the speed left ±2 mph within ±1 s, and for how long"
    );
    s.push('\n');
    s.push_str(&drivability_table(results));
    s
}

/// A result's drivability figures as the tables print them, in
/// [`DRIVABILITY_COLUMNS`]' order.
pub fn drivability_cells(r: &CycleResult) -> [String; 8] {
    let d = &r.drivability;
    [
        format!("{:.1} ({:.1})", d.peak_jerk_mps3, d.peak_jerk_time_s),
        format!("{:.2}", d.peak_jerk_1s_mps3),
        format!("{:.2}", d.over_comfort_s),
        format!("{:.2} ({:.2})", d.reverse_s, d.min_speed_kph),
        format!("{:.2}", d.mode_changes_per_km),
        format!("{:.2}", d.band_applications_per_km),
        format!("{:.0}", d.max_slip_rpm()),
        format!("{:.2}", d.band_friction_energy_j() / 1000.0),
    ]
}

/// The drivability columns: a terminal's heading, a document's heading.
pub const DRIVABILITY_COLUMNS: [(&str, &str); 8] = [
    ("jerk peak (at s)", "jerk peak, m/s³ (at s)"),
    ("1 s jerk", "1 s jerk, m/s³"),
    ("over s", "over the bound, s"),
    ("reverse s (km/h)", "backwards, s (lowest km/h)"),
    ("modes/km", "mode changes /km"),
    ("bands/km", "band applications /km"),
    ("slip rpm", "largest slip, rpm"),
    ("band kJ", "band friction, kJ"),
];

/// The drivability figures as a table for a terminal, a row per car and
/// cycle (`crate::drivability` says how each is measured).
pub fn drivability_table(results: &[CycleResult]) -> String {
    let mut s = String::new();
    let widths: Vec<usize> = DRIVABILITY_COLUMNS
        .iter()
        .enumerate()
        .map(|(k, (head, _))| {
            results.iter().map(|r| drivability_cells(r)[k].len()).chain([head.len()]).max().unwrap_or(0)
        })
        .collect();
    let _ = write!(s, "{:<8} {:<12}", "cycle", "car");
    for ((head, _), w) in DRIVABILITY_COLUMNS.iter().zip(&widths) {
        let _ = write!(s, " {head:>w$}");
    }
    s.push('\n');
    for r in results {
        let _ = write!(s, "{:<8} {:<12}", r.cycle, r.powertrain.name());
        for (cell, w) in drivability_cells(r).iter().zip(&widths) {
            let _ = write!(s, " {cell:>w$}");
        }
        s.push('\n');
    }
    let _ = writeln!(
        s,
        "jerk in m/s³: its peak over 0.1 s, and its largest 1 s average; over s: the time that average is above the comfort bound \
(ISO 15622's for an automatic controller: 5 m/s³ below 5 m/s, 2.5 from 20 m/s); reverse: time moving backwards, and the lowest speed; \
slip: the largest slip a band took up; band kJ: its friction's energy, all applications"
    );
    s
}
