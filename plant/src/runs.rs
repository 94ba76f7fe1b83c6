//! Open-loop runs (fixed actuators, no ECU), their CSV and the figures a run
//! is judged by (Table 2). The paper's three runs with Table 1's settings
//! are `hev_sim::open_loop::PaperRun`.
use std::io::{self, Write};

use crate::model::{Actuators, Environment, Plant, Sample, StepError};
use crate::params::VehicleParams;

/// A finished run: samples every `sample_every_s`, and the plant at its end.
pub struct RunResult {
    /// Samples, the first at t = 0.
    pub samples: Vec<Sample>,
    /// The plant after the last step.
    pub plant: Plant,
}

/// Runs a plant with fixed actuators for `duration_s`.
pub fn run_open_loop(
    params: &VehicleParams,
    act: &Actuators,
    env: &Environment,
    duration_s: f64,
    sample_every_s: f64,
) -> Result<RunResult, StepError> {
    let mut plant = Plant::new(params.clone());
    let dt = params.solver.step_s;
    let steps = (duration_s / dt).round() as u64;
    let every = ((sample_every_s / dt).round() as u64).max(1);
    let mut samples = Vec::with_capacity((steps / every + 2) as usize);
    samples.push(plant.sample());
    for i in 1..=steps {
        plant.advance(act, env)?;
        if i % every == 0 {
            samples.push(plant.sample());
        }
    }
    Ok(RunResult { samples, plant })
}

/// The CSV columns, in order (docs/commands.md gives the sign conventions).
pub const CSV_HEADER: &str = "time_s,engine_speed_rpm,engine_torque_nm,turbine_speed_rpm,mg_speed_rpm,mg_torque_nm,mg_current_a,carrier_speed_rpm,ring_speed_rpm,sun_speed_rpm,rear_wheel_speed_rpm,front_wheel_speed_rpm,vehicle_speed_kph,soc_pct,fuel_rate_g_per_s,fuel_used_g,distance_m,battery_voltage_v,battery_current_a,sun_band_force_n,ring_band_force_n,sun_band_torque_nm,ring_band_torque_nm,slip_rear";

/// A sample's time as the integer number of microseconds it stands for
/// (steps × step): the sum of many 1 ms steps drifts in its last digits
/// (`1.9999999999998905`), the step count does not.
pub fn exact_time(time_s: f64) -> String {
    let us = (time_s * 1e6).round() as i64;
    let (sign, us) = if us < 0 { ("-", -us) } else { ("", us) };
    let (s, frac) = (us / 1_000_000, us % 1_000_000);
    if frac == 0 {
        format!("{sign}{s}")
    } else {
        let digits = format!("{frac:06}");
        format!("{sign}{s}.{}", digits.trim_end_matches('0'))
    }
}

/// The number of CSV columns.
pub const CSV_COLUMNS: usize = 24;

/// A sample's values in [`CSV_HEADER`]'s order (time as the exact step
/// time, see [`exact_time`]): the one place that maps a sample to columns,
/// for the CSV and for dataframes.
pub fn csv_values(s: &Sample) -> [f64; CSV_COLUMNS] {
    [
        (s.time_s * 1e6).round() / 1e6,
        s.engine_speed_rpm,
        s.engine_torque_nm,
        s.turbine_speed_rpm,
        s.mg_speed_rpm,
        s.mg_torque_nm,
        s.mg_current_a,
        s.carrier_speed_rpm,
        s.ring_speed_rpm,
        s.sun_speed_rpm,
        s.rear_wheel_speed_rpm,
        s.front_wheel_speed_rpm,
        s.vehicle_speed_kph,
        s.soc_pct,
        s.fuel_rate_g_per_s,
        s.fuel_used_g,
        s.distance_m,
        s.battery_voltage_v,
        s.battery_current_a,
        s.sun_band_force_n,
        s.ring_band_force_n,
        s.sun_band_torque_nm,
        s.ring_band_torque_nm,
        s.slip_rear,
    ]
}

/// Writes samples as CSV with a header row (full precision; time as
/// [`exact_time`]).
pub fn write_csv<W: Write>(mut w: W, samples: &[Sample]) -> io::Result<()> {
    writeln!(w, "{CSV_HEADER}")?;
    for s in samples {
        let v = csv_values(s);
        write!(w, "{}", exact_time(s.time_s))?;
        for x in &v[1..] {
            write!(w, ",{x}")?;
        }
        writeln!(w)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::exact_time;

    #[test]
    fn the_header_names_every_value() {
        assert_eq!(super::CSV_HEADER.split(',').count(), super::CSV_COLUMNS);
    }

    #[test]
    fn times_print_as_the_steps_they_stand_for() {
        assert_eq!(exact_time(1.9999999999998905), "2");
        assert_eq!(exact_time(0.010000000000000002), "0.01");
        assert_eq!(exact_time(12.345), "12.345");
        assert_eq!(exact_time(0.0), "0");
        assert_eq!(exact_time(-0.5), "-0.5");
        let mut t = 0.0;
        for _ in 0..1_369_000 {
            t += 0.001;
        }
        assert_eq!(exact_time(t), "1369");
    }
}

/// The figures a run is judged by.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary {
    /// Mean over the last tenth of the run.
    pub settled_engine_speed_rpm: f64,
    /// Mean over the last tenth of the run.
    pub settled_mg_speed_rpm: f64,
    /// Mean over the last tenth of the run.
    pub settled_carrier_speed_rpm: f64,
    /// At the end.
    pub final_vehicle_speed_kph: f64,
    /// At the start and the end.
    pub soc_start_pct: f64,
    /// At the end.
    pub soc_end_pct: f64,
    /// Fuel used.
    pub fuel_used_g: f64,
    /// Distance.
    pub distance_m: f64,
    /// Energy the half shafts delivered to the driven wheels.
    pub wheel_energy_kwh: f64,
    /// Fuel mass per energy delivered to the wheels (Table 2).
    pub fuel_consumption_g_per_kwh: Option<f64>,
    /// Distance per litre of fuel at the vehicle file's fuel density (Table
    /// 2). None without fuel, and None when the car ended behind its start
    /// (`rolled_back`): a mileage is never negative.
    pub mileage_km_per_l: Option<f64>,
    /// The car ended more than 1 m behind where it started (e.g. on a
    /// grade, no brake; a held car's creep of centimetres is not).
    pub rolled_back: bool,
    /// Energy balance residual over the sources.
    pub energy_residual_rel: f64,
    /// Net chemical energy drawn from the cells, ∫ V_oc·I_b (positive:
    /// discharged), kWh.
    pub battery_net_kwh: f64,
    /// Fuel energy at the lower heating value, kWh.
    pub fuel_energy_kwh: f64,
    /// Engine (shaft) work, kWh.
    pub engine_work_kwh: f64,
}

/// How a run's fuel was corrected for the battery's charge balance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CorrectionMethod {
    /// SAE J1711's criterion: the net battery energy is within ±1 % of the
    /// fuel energy, so the raw fuel stands.
    WithinTolerance,
    /// The fuel the engine would burn to put the net battery energy back (or
    /// that the surplus saved): ΔE / (η_engine · η_charge) at the run's own
    /// engine efficiency and the car's charge-path efficiency (engine shaft
    /// to cells, in steady Charging).
    Equivalent {
        /// Engine work over fuel energy in this run.
        engine_efficiency: f64,
        /// Energy stored in the cells per engine work, in Charging.
        charge_efficiency: f64,
    },
    /// The run burnt no fuel or did no engine work: no efficiency to
    /// correct at.
    NotPossible,
}

/// Table 2's figures corrected for the charge balance.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FuelCorrection {
    /// How.
    pub method: CorrectionMethod,
    /// Net battery energy over fuel energy.
    pub net_energy_share: f64,
    /// Fuel plus (or less) the fuel-equivalent of the net battery energy.
    pub corrected_fuel_g: f64,
    /// Corrected fuel per wheel energy.
    pub fuel_consumption_g_per_kwh: Option<f64>,
    /// Distance per litre of corrected fuel.
    pub mileage_km_per_l: Option<f64>,
}

/// Below 1 kJ at the wheels (a held car creeping) there is no fuel
/// consumption per wheel energy to speak of.
pub const MIN_WHEEL_KWH: f64 = 1.0 / 3600.0;
/// Below 1 m travelled there is no mileage to speak of.
pub const MIN_DISTANCE_M: f64 = 1.0;

/// Table 2's fuel consumption: fuel per wheel energy (none below 1 kJ).
fn g_per_kwh(fuel_g: f64, wheel_kwh: f64) -> Option<f64> {
    (wheel_kwh > MIN_WHEEL_KWH).then(|| fuel_g / wheel_kwh)
}

/// Table 2's mileage: distance per litre (none without fuel or below 1 m).
fn km_per_l(distance_m: f64, fuel_g: f64, density_g_per_l: f64) -> Option<f64> {
    (fuel_g > 1e-9 && distance_m > MIN_DISTANCE_M).then(|| (distance_m / 1000.0) / (fuel_g / density_g_per_l))
}

/// SAE J1711's net-energy-change tolerance: ±1 % of the fuel energy.
pub const J1711_TOLERANCE: f64 = 0.01;

impl Summary {
    /// Corrects the fuel for the net battery energy (SAE J1711's criterion,
    /// then the equivalent fuel at the run's own engine efficiency and the
    /// given charge-path efficiency).
    pub fn corrected(&self, charge_efficiency: f64, fuel_density_g_per_l: f64, lhv_mj_per_kg: f64) -> FuelCorrection {
        let share = if self.fuel_energy_kwh > 0.0 { self.battery_net_kwh / self.fuel_energy_kwh } else { 0.0 };
        let eta_e = if self.fuel_energy_kwh > 0.0 { self.engine_work_kwh / self.fuel_energy_kwh } else { 0.0 };
        let (method, fuel) = if self.fuel_energy_kwh > 0.0 && share.abs() <= J1711_TOLERANCE {
            (CorrectionMethod::WithinTolerance, self.fuel_used_g)
        } else if eta_e > 0.0 && charge_efficiency > 0.0 && charge_efficiency.is_finite() {
            // kWh of battery energy -> kWh of fuel energy -> grams.
            let fuel_kwh = self.battery_net_kwh / (eta_e * charge_efficiency);
            let g = fuel_kwh * 3.6 / lhv_mj_per_kg * 1000.0;
            (
                CorrectionMethod::Equivalent { engine_efficiency: eta_e, charge_efficiency },
                (self.fuel_used_g + g).max(0.0),
            )
        } else {
            (CorrectionMethod::NotPossible, self.fuel_used_g)
        };
        let wheel = self.wheel_energy_kwh;
        FuelCorrection {
            method,
            net_energy_share: share,
            corrected_fuel_g: fuel,
            fuel_consumption_g_per_kwh: g_per_kwh(fuel, wheel).filter(|_| method != CorrectionMethod::NotPossible),
            mileage_km_per_l: km_per_l(self.distance_m, fuel, fuel_density_g_per_l)
                .filter(|_| method != CorrectionMethod::NotPossible),
        }
    }
}

/// Summarises a run.
pub fn summarise(r: &RunResult) -> Summary {
    let n = r.samples.len();
    let tail = &r.samples[n - (n / 10).max(1)..];
    let mean = |f: fn(&Sample) -> f64| tail.iter().map(f).sum::<f64>() / tail.len() as f64;
    let last = r.samples[n - 1];
    let e = r.plant.energy();
    let wheel_kwh = e.wheel_drive_j / 3.6e6;
    let fuel = last.fuel_used_g;
    let density = r.plant.params().engine.fuel_density_g_per_l;
    let sources = e.engine_j.abs() + e.battery_chemical_j.abs();
    Summary {
        settled_engine_speed_rpm: mean(|s| s.engine_speed_rpm),
        settled_mg_speed_rpm: mean(|s| s.mg_speed_rpm),
        settled_carrier_speed_rpm: mean(|s| s.carrier_speed_rpm),
        final_vehicle_speed_kph: last.vehicle_speed_kph,
        soc_start_pct: r.samples[0].soc_pct,
        soc_end_pct: last.soc_pct,
        fuel_used_g: fuel,
        distance_m: last.distance_m,
        wheel_energy_kwh: wheel_kwh,
        fuel_consumption_g_per_kwh: g_per_kwh(fuel, wheel_kwh),
        mileage_km_per_l: km_per_l(last.distance_m, fuel, density),
        rolled_back: last.distance_m < -MIN_DISTANCE_M,
        energy_residual_rel: if sources > 0.0 { r.plant.energy_residual_j() / sources } else { 0.0 },
        battery_net_kwh: e.battery_chemical_j / 3.6e6,
        fuel_energy_kwh: fuel / 1000.0 * r.plant.params().engine.fuel_lower_heating_value_mj_per_kg / 3.6,
        engine_work_kwh: e.engine_j / 3.6e6,
    }
}
