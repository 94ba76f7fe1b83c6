//! The plant's step: the 1 ms reference and the longer steps that give its
//! answers (#33).
//!
//! The vehicle file's step (the paper's car: 1 ms) is the reference: the
//! lockstep bus runs it and its traces and CSVs are pinned bit for bit
//! (`tests/pins.py`). A closed loop's plant step must divide the ECU's 10 ms
//! task; of those, [`VALIDATED_STEPS_MS`] are the ones held to
//! [`TOLERANCES`] against the reference by `sim/tests/plant_step.rs` (UDDS,
//! HWFET, the paper's three runs, Fig. 8's variant, Table 2, the audit).
//! [`FAST_STEP_MS`] is what the fuel-economy front ends (`hev cycles`, `hev
//! sweep`, hevrig) run unless told otherwise: ten times fewer plant steps.
//!
//! Why a 10 ms step holds them: the step is linearly implicit (stable at any
//! length), the propeller shaft's spring trapezoidal and the DC machine's
//! midpoint rule keep the energy books, and the fuel is integrated at the
//! point the engine's work is booked at (`plant/src/model/mod.rs`), so the
//! step's own error stays second order where a cycle's figures add it up.
use hev_plant::VehicleParams;

use crate::SimError;
use crate::cycle::Cycle;
use crate::cycle_results::{self, Powertrain};
use crate::results::{self, FuelBasis, RunRecord};
use crate::{Scenario, closed_loop};

/// The ECU's task period: a closed loop's plant step divides it.
pub const ECU_PERIOD_MS: u64 = 10;

/// The steps held to [`TOLERANCES`] against the 1 ms reference.
pub const VALIDATED_STEPS_MS: [u64; 4] = [1, 2, 5, 10];

/// The step the fuel-economy front ends take by default.
pub const FAST_STEP_MS: u64 = 10;

/// The reference step (the paper's vehicle file's).
pub const REFERENCE_STEP_MS: u64 = 1;

/// What "the same answer" is: how far a validated step's figures may lie
/// from the reference's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tolerances {
    /// A drive cycle's fuel, relative.
    pub cycle_fuel_rel: f64,
    /// A drive cycle's end SOC, relative.
    pub cycle_end_soc_rel: f64,
    /// The EPA tracking violations a cycle may have (the reference has 0).
    pub cycle_tracking_violations: u32,
    /// A paper run's settled engine, MG and carrier speeds (Figs. 7–9), rpm.
    pub settled_speed_rpm: f64,
    /// A paper run's final vehicle speed (Figs. 7 and 9), km/h.
    pub vehicle_speed_kph: f64,
    /// Table 2's g/kWh and km/L, raw and corrected, relative.
    pub table2_rel: f64,
}

/// The tolerances (#33).
pub const TOLERANCES: Tolerances = Tolerances {
    cycle_fuel_rel: 0.005,
    cycle_end_soc_rel: 0.005,
    cycle_tracking_violations: 0,
    settled_speed_rpm: 1.0,
    vehicle_speed_kph: 0.1,
    table2_rel: 0.005,
};

/// `params` with a plant step of `step_ms` (one integrator step each),
/// refused with the reason unless it is one of [`VALIDATED_STEPS_MS`].
pub fn with_step_ms(params: &VehicleParams, step_ms: u64) -> Result<VehicleParams, SimError> {
    if !VALIDATED_STEPS_MS.contains(&step_ms) {
        return Err(SimError::StepNotValidated { step_ms });
    }
    let mut p = params.clone();
    p.solver.step_s = step_ms as f64 / 1000.0;
    p.solver.substeps = 1;
    Ok(p)
}

/// The plant step a front end runs: `asked` (refused unless validated), or
/// [`FAST_STEP_MS`] unless the overrides `sets` (`section.key=VALUE`) set
/// `solver.step_s` themselves, in which case the vehicle's own.
pub fn choose(params: &VehicleParams, asked: Option<u64>, sets: &[String]) -> Result<VehicleParams, SimError> {
    let set_by_hand = sets.iter().any(|s| s.split('=').next().is_some_and(|k| k.trim() == "solver.step_s"));
    match (asked, set_by_hand) {
        (Some(ms), true) => Err(SimError::StepTwice { step_ms: ms }),
        (Some(ms), false) => with_step_ms(params, ms),
        (None, true) => Ok(params.clone()),
        (None, false) => with_step_ms(params, FAST_STEP_MS),
    }
}

/// One figure of a step beside the reference's, and its bound.
#[derive(Clone, Debug, PartialEq)]
pub struct Deviation {
    /// What it is ("udds hybrid fuel g", "synergy settled MG rpm").
    pub name: String,
    /// The reference's.
    pub reference: f64,
    /// The step's.
    pub value: f64,
    /// |value − reference| (relative where the bound is).
    pub error: f64,
    /// The largest accepted error.
    pub bound: f64,
    /// Relative (`error` over |reference|) or absolute.
    pub relative: bool,
}

impl Deviation {
    fn absolute(name: String, reference: f64, value: f64, bound: f64) -> Self {
        Deviation { name, reference, value, error: (value - reference).abs(), bound, relative: false }
    }

    fn relative(name: String, reference: f64, value: f64, bound: f64) -> Self {
        let error = (value - reference).abs() / reference.abs().max(f64::MIN_POSITIVE);
        Deviation { name, reference, value, error, bound, relative: true }
    }

    /// Within its bound (a NaN is not).
    pub fn holds(&self) -> bool {
        self.error <= self.bound
    }
}

/// The figures a step is judged on, of one vehicle at one step.
#[derive(Clone, Debug)]
pub struct Figures {
    /// Each of [`JUDGED_CYCLES`]: (its label, fuel g, end SOC %, EPA
    /// tracking violations).
    pub cycles: Vec<(String, f64, f64, u32)>,
    /// Each of [`JUDGED_CYCLES`]'s drivability: (label, peak jerk m/s³, its
    /// 1 s average's peak, time over the comfort bound s, mode switches,
    /// largest band slip rpm, band friction kJ). Shown beside the
    /// reference's, not held to a tolerance ([`Figures::shown_against`]).
    pub drivability: Vec<(String, [f64; 6])>,
    /// The paper's runs and Fig. 8's variant, as `hev run all` records them.
    pub runs: Vec<RunRecord>,
    /// The audit's checks that failed at this step (`hev audit`).
    pub audit_failures: Vec<String>,
}

/// The cycle runs a step is judged on: (cycle, car, initial SOC %). From
/// the cycles' 55 % the hybrid's battery barely works (the ECU holds it in
/// ICE only: its end SOC is the start's to 4 digits, at any step), so UDDS
/// also starts at 35 % (Charging at the stops: +18 points) and at 75 %
/// (Synergy: −11 points), where the end SOC is a figure that can move. The
/// ECMS car drives as the hybrid does on these cycles.
pub const JUDGED_CYCLES: [(&str, Powertrain, f64); 6] = [
    ("udds", Powertrain::Hybrid, 55.0),
    ("udds", Powertrain::Conventional, 55.0),
    ("hwfet", Powertrain::Hybrid, 55.0),
    ("hwfet", Powertrain::Conventional, 55.0),
    ("udds", Powertrain::Hybrid, 35.0),
    ("udds", Powertrain::Hybrid, 75.0),
];

impl Figures {
    /// Runs [`JUDGED_CYCLES`], the paper's runs, Fig. 8's
    /// variant and the audit on `params` as they are (their step included).
    pub fn of(params: &VehicleParams) -> Result<Self, SimError> {
        let basis = FuelBasis::of(params).map_err(|source| SimError::Plant { t_ms: 0, source })?;
        let (mut cycles, mut drivability) = (Vec::new(), Vec::new());
        for (name, p, soc) in JUDGED_CYCLES {
            let c = Cycle::built_in(name).ok_or_else(|| SimError::NoCycle { scenario: name.into() })?;
            let sc = cycle_results::scenario(&c, p, soc);
            let (r, _) = cycle_results::run(&sc, p, params, &basis)?;
            let label = format!("{name} {} from {soc} %", p.name());
            let d = &r.drivability;
            drivability.push((
                label.clone(),
                [
                    d.peak_jerk_mps3,
                    d.peak_jerk_1s_mps3,
                    d.over_comfort_s,
                    f64::from(r.mode_switches),
                    d.max_slip_rpm(),
                    d.band_friction_energy_j() / 1000.0,
                ],
            ));
            cycles.push((label, r.summary.fuel_used_g, r.summary.soc_end_pct, r.tracking.violations));
        }
        let mut runs = Vec::new();
        for name in results::PAPER_RUNS {
            let sc = Scenario::load(name)?;
            let r = closed_loop::run(&sc, params, None, false)?;
            runs.push(RunRecord::of(name, "", &r, &basis));
        }
        let (sc, p8) = results::fig8_variant(params)?;
        let basis8 = FuelBasis::of(&p8).map_err(|source| SimError::Plant { t_ms: 0, source })?;
        runs.push(RunRecord::of(&sc.name, "", &closed_loop::run(&sc, &p8, None, false)?, &basis8));
        let audit = hev_plant::audit::all(params).map_err(|source| SimError::Plant { t_ms: 0, source })?;
        let audit_failures = audit.iter().filter(|a| !a.pass).map(|a| a.name.to_string()).collect();
        Ok(Figures { cycles, drivability, runs, audit_failures })
    }

    /// Every figure beside the reference's, with [`TOLERANCES`]'s bound.
    pub fn against(&self, reference: &Figures) -> Vec<Deviation> {
        let t = TOLERANCES;
        let mut out = Vec::new();
        for ((n, fuel, soc, viol), (_, rfuel, rsoc, rviol)) in self.cycles.iter().zip(&reference.cycles) {
            out.push(Deviation::relative(format!("{n} fuel g"), *rfuel, *fuel, t.cycle_fuel_rel));
            out.push(Deviation::relative(format!("{n} end SOC %"), *rsoc, *soc, t.cycle_end_soc_rel));
            // the step's own count against the bound, not its difference
            // from the reference's: a reference's violations excuse nothing
            let (viol, rviol) = (f64::from(*viol), f64::from(*rviol));
            out.push(Deviation {
                name: format!("{n} EPA tracking violations"),
                reference: rviol,
                value: viol,
                error: viol,
                bound: f64::from(t.cycle_tracking_violations),
                relative: false,
            });
        }
        for (r, rr) in self.runs.iter().zip(&reference.runs) {
            let (s, rs) = (&r.summary, &rr.summary);
            let rpm = |what: &str, a: f64, b: f64| {
                Deviation::absolute(format!("{} {what}", r.name), b, a, t.settled_speed_rpm)
            };
            out.push(rpm("settled engine rpm", s.settled_engine_speed_rpm, rs.settled_engine_speed_rpm));
            out.push(rpm("settled MG rpm", s.settled_mg_speed_rpm, rs.settled_mg_speed_rpm));
            out.push(rpm("settled carrier rpm", s.settled_carrier_speed_rpm, rs.settled_carrier_speed_rpm));
            out.push(Deviation::absolute(
                format!("{} final km/h", r.name),
                rs.final_vehicle_speed_kph,
                s.final_vehicle_speed_kph,
                t.vehicle_speed_kph,
            ));
            let table2 = [
                ("g/kWh", s.fuel_consumption_g_per_kwh, rs.fuel_consumption_g_per_kwh),
                ("km/L", s.mileage_km_per_l, rs.mileage_km_per_l),
                ("corrected g/kWh", r.corrected.fuel_consumption_g_per_kwh, rr.corrected.fuel_consumption_g_per_kwh),
                ("corrected km/L", r.corrected.mileage_km_per_l, rr.corrected.mileage_km_per_l),
            ];
            for (what, a, b) in table2 {
                match (a, b) {
                    (Some(a), Some(b)) => {
                        out.push(Deviation::relative(format!("{} Table 2 {what}", r.name), b, a, t.table2_rel));
                    }
                    (None, None) => {}
                    // one has the figure and the other not: never the same answer
                    (a, b) => out.push(Deviation::absolute(
                        format!("{} Table 2 {what} (one of the two has none)", r.name),
                        b.unwrap_or(f64::NAN),
                        a.unwrap_or(f64::NAN),
                        0.0,
                    )),
                }
            }
        }
        for name in &self.audit_failures {
            out.push(Deviation::absolute(format!("audit: {name}"), 0.0, 1.0, 0.0));
        }
        out
    }

    /// The drivability figures beside the reference's, relative errors with
    /// no bound: a longer step smooths the launches' transients (the 10 ms
    /// step's peak jerk on UDDS is 9 % below the 1 ms step's), so the fast
    /// step is for energy figures, and the reference for drivability.
    pub fn shown_against(&self, reference: &Figures) -> Vec<Deviation> {
        const NAMES: [&str; 6] =
            ["peak jerk m/s3", "1 s jerk m/s3", "over comfort s", "mode switches", "max band slip rpm", "band kJ"];
        let mut out = Vec::new();
        for ((n, v), (_, rv)) in self.drivability.iter().zip(&reference.drivability) {
            for ((what, a), b) in NAMES.iter().zip(v).zip(rv) {
                out.push(Deviation::relative(format!("{n} {what}"), *b, *a, f64::NAN));
            }
        }
        out
    }
}

/// Deviations as a table: name, reference, step, error, bound, verdict
/// (`shown` where there is no bound).
pub fn to_table(step_ms: u64, deviations: &[Deviation]) -> String {
    use std::fmt::Write as _;
    let mut s = format!(
        "{:<44} {:>14} {:>14} {:>10} {:>8}\n",
        "figure",
        format!("{REFERENCE_STEP_MS} ms"),
        format!("{step_ms} ms"),
        "error",
        "bound"
    );
    for d in deviations {
        let (e, b) = if d.relative {
            (format!("{:.3} %", d.error * 100.0), format!("{:.1} %", d.bound * 100.0))
        } else {
            (format!("{:.4}", d.error), format!("{}", d.bound))
        };
        if d.bound.is_nan() {
            let _ = writeln!(s, "{:<44} {:>14.4} {:>14.4} {:>10} {:>8} shown", d.name, d.reference, d.value, e, "-");
            continue;
        }
        let _ = writeln!(
            s,
            "{:<44} {:>14.4} {:>14.4} {:>10} {:>8} {}",
            d.name,
            d.reference,
            d.value,
            e,
            b,
            if d.holds() { "PASS" } else { "FAIL" }
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_validated_steps_are_taken() {
        let p = VehicleParams::paper();
        for ms in VALIDATED_STEPS_MS {
            let q = with_step_ms(&p, ms).expect("validated");
            assert_eq!((q.solver.step_s, q.solver.substeps), (ms as f64 / 1000.0, 1));
        }
        for ms in [0, 3, 4, 20] {
            let e = with_step_ms(&p, ms).expect_err("not validated").to_string();
            assert!(e.contains(&format!("{ms} ms")) && e.contains("1, 2, 5, 10"), "{e}");
        }
    }

    /// Two made-up figure sets, one a copy of the other with each kind of
    /// figure moved: the comparison finds each, with its bound.
    fn made_up() -> Figures {
        let summary = hev_plant::runs::Summary {
            settled_engine_speed_rpm: 1500.0,
            settled_mg_speed_rpm: -2000.0,
            settled_carrier_speed_rpm: 450.0,
            final_vehicle_speed_kph: 77.0,
            soc_start_pct: 50.0,
            soc_end_pct: 44.0,
            fuel_used_g: 45.0,
            distance_m: 500.0,
            wheel_energy_kwh: 0.1,
            fuel_consumption_g_per_kwh: Some(335.0),
            mileage_km_per_l: Some(7.7),
            rolled_back: false,
            energy_residual_rel: 0.0,
            battery_net_kwh: 0.07,
            fuel_energy_kwh: 0.5,
            engine_work_kwh: 0.13,
        };
        let corrected = hev_plant::runs::FuelCorrection {
            method: hev_plant::runs::CorrectionMethod::WithinTolerance,
            net_energy_share: 0.0,
            corrected_fuel_g: 45.0,
            fuel_consumption_g_per_kwh: Some(500.0),
            mileage_km_per_l: Some(5.0),
        };
        Figures {
            cycles: vec![("udds hybrid from 55 %".into(), 840.0, 55.0, 0)],
            drivability: vec![("udds hybrid from 55 %".into(), [9.8, 1.5, 0.0, 30.0, 155.0, 0.48])],
            runs: vec![RunRecord {
                name: "synergy".into(),
                samples_csv: String::new(),
                ring_to_sun_ratio: 2.0,
                summary,
                corrected,
                modes: Vec::new(),
            }],
            audit_failures: Vec::new(),
        }
    }

    #[test]
    fn the_comparison_finds_each_moved_figure_against_its_bound() {
        let reference = made_up();
        let same = reference.against(&reference);
        assert_eq!(same.len(), 3 + 4 + 4);
        assert!(same.iter().all(|d| d.holds() && d.error == 0.0), "{same:?}");
        let mut moved = made_up();
        moved.cycles[0].1 = 840.0 * 1.004; // within 0.5 %
        moved.cycles[0].2 = 55.0 * 1.006; // beyond
        moved.cycles[0].3 = 1;
        moved.runs[0].summary.settled_mg_speed_rpm = -2000.0 + 1.5; // beyond 1 rpm
        moved.runs[0].summary.settled_engine_speed_rpm = 1500.0 - 0.5; // within
        moved.runs[0].summary.final_vehicle_speed_kph = 77.0 + 0.2; // beyond 0.1 km/h
        moved.runs[0].corrected.mileage_km_per_l = Some(5.0 * 0.99); // beyond 0.5 %
        moved.runs[0].summary.fuel_consumption_g_per_kwh = None; // one has it, the other not
        moved.audit_failures = vec!["a check".into()];
        let d = moved.against(&reference);
        let failing: Vec<&str> = d.iter().filter(|x| !x.holds()).map(|x| x.name.as_str()).collect();
        assert_eq!(
            failing,
            [
                "udds hybrid from 55 % end SOC %",
                "udds hybrid from 55 % EPA tracking violations",
                "synergy settled MG rpm",
                "synergy final km/h",
                "synergy Table 2 g/kWh (one of the two has none)",
                "synergy Table 2 corrected km/L",
                "audit: a check",
            ]
        );
        let fuel = &d[0];
        assert!(fuel.relative && (fuel.error - 0.004).abs() < 1e-12 && fuel.bound == 0.005, "{fuel:?}");
        let rpm = d.iter().find(|x| x.name == "synergy settled MG rpm").unwrap();
        assert!(!rpm.relative && (rpm.error - 1.5).abs() < 1e-12 && rpm.reference == -2000.0, "{rpm:?}");
        // the step's own violations count, not their difference from the
        // reference's: a reference that leaves the envelope excuses nothing
        let (mut bad_ref, mut bad) = (made_up(), made_up());
        (bad_ref.cycles[0].3, bad.cycles[0].3) = (2, 2);
        assert!(!bad.against(&bad_ref)[2].holds());
        let nan = Deviation { error: f64::NAN, ..fuel.clone() };
        assert!(!nan.holds(), "a NaN never holds");
        let table = to_table(10, &d);
        assert!(table.contains("10 ms") && table.matches("FAIL").count() == 7 && table.contains("PASS"), "{table}");
    }

    #[test]
    fn drivability_is_shown_with_its_relative_error_and_no_bound() {
        let reference = made_up();
        let mut moved = made_up();
        moved.drivability[0].1[0] = 9.8 * 0.9;
        let d = moved.shown_against(&reference);
        assert_eq!(d.len(), 6);
        assert!((d[0].error - 0.1).abs() < 1e-12 && d[0].bound.is_nan() && d[0].name.ends_with("peak jerk m/s3"));
        assert!(d[1..].iter().all(|x| x.error == 0.0));
        let table = to_table(10, &d);
        assert_eq!(table.matches("shown").count(), 6, "{table}");
        assert!(!table.contains("PASS") && !table.contains("FAIL"));
    }

    #[test]
    fn the_fast_step_unless_the_overrides_set_one() {
        let p = VehicleParams::paper();
        assert_eq!(choose(&p, None, &[]).expect("fast").solver.step_s, 0.01);
        let own = vec!["solver.step_s=0.002".to_string()];
        let mut q = p.clone();
        q.solver.step_s = 0.002;
        assert_eq!(choose(&q, None, &own).expect("its own").solver.step_s, 0.002);
        assert_eq!(choose(&p, Some(1), &["vehicle.mass_kg=1200".into()]).expect("asked").solver.step_s, 0.001);
        let e = choose(&q, Some(5), &own).expect_err("twice").to_string();
        assert!(e.contains("solver.step_s") && e.contains("--step-ms"), "{e}");
    }
}
