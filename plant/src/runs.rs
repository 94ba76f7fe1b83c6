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

/// A sample from its values in [`CSV_HEADER`]'s order ([`csv_values`]'s
/// inverse). The fields the CSV does not carry (the MG drive's duty and
/// limit flag, the battery's current limits, the service brake) are zero.
pub fn from_csv_values(v: &[f64; CSV_COLUMNS]) -> Sample {
    Sample {
        time_s: v[0],
        engine_speed_rpm: v[1],
        engine_torque_nm: v[2],
        turbine_speed_rpm: v[3],
        mg_speed_rpm: v[4],
        mg_torque_nm: v[5],
        mg_current_a: v[6],
        carrier_speed_rpm: v[7],
        ring_speed_rpm: v[8],
        sun_speed_rpm: v[9],
        rear_wheel_speed_rpm: v[10],
        front_wheel_speed_rpm: v[11],
        vehicle_speed_kph: v[12],
        soc_pct: v[13],
        fuel_rate_g_per_s: v[14],
        fuel_used_g: v[15],
        distance_m: v[16],
        battery_voltage_v: v[17],
        battery_current_a: v[18],
        sun_band_force_n: v[19],
        ring_band_force_n: v[20],
        sun_band_torque_nm: v[21],
        ring_band_torque_nm: v[22],
        slip_rear: v[23],
        ..Sample::default()
    }
}

/// Why a samples CSV could not be read: the line (1 is the header) and
/// what was wrong there.
#[derive(Debug, PartialEq)]
pub struct CsvError {
    /// The line, from 1.
    pub line: usize,
    /// What was wrong.
    pub why: String,
}

impl core::fmt::Display for CsvError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "line {}: {}", self.line, self.why)
    }
}

impl std::error::Error for CsvError {}

/// Reads what [`write_csv`] wrote: the header must be [`CSV_HEADER`], and
/// every row its number of finite values (a NaN or a cut line is refused,
/// naming its line and column).
pub fn read_csv<R: io::BufRead>(r: R) -> Result<Vec<Sample>, CsvError> {
    let mut lines = r.lines();
    let io_error = |line: usize, e: io::Error| CsvError { line, why: e.to_string() };
    match lines.next() {
        Some(Ok(h)) if h == CSV_HEADER => {}
        Some(Ok(h)) => {
            return Err(CsvError { line: 1, why: format!("not a samples CSV: the header is {h:?}, not hev's") });
        }
        Some(Err(e)) => return Err(io_error(1, e)),
        None => return Err(CsvError { line: 1, why: "empty: no header".into() }),
    }
    let names: Vec<&str> = CSV_HEADER.split(',').collect();
    let mut samples = Vec::new();
    for (k, line) in lines.enumerate() {
        let n = k + 2;
        let line = line.map_err(|e| io_error(n, e))?;
        let mut v = [0.0; CSV_COLUMNS];
        let mut cells = line.split(',');
        for (i, x) in v.iter_mut().enumerate() {
            let cell = cells
                .next()
                .ok_or_else(|| CsvError { line: n, why: format!("{} values, {CSV_COLUMNS} expected", i) })?;
            *x = cell
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| CsvError { line: n, why: format!("{} is {cell:?}, not a finite number", names[i]) })?;
        }
        if cells.next().is_some() {
            return Err(CsvError { line: n, why: format!("more than {CSV_COLUMNS} values") });
        }
        samples.push(from_csv_values(&v));
    }
    Ok(samples)
}

/// Writes samples as CSV with a header row (full precision; time as
/// [`exact_time`]).
pub fn write_csv<'a, W: Write>(mut w: W, samples: impl IntoIterator<Item = &'a Sample>) -> io::Result<()> {
    writeln!(w, "{CSV_HEADER}")?;
    for s in samples {
        write_csv_row(&mut w, s)?;
    }
    Ok(())
}

/// One sample's CSV line (after a [`CSV_HEADER`] line): what a process
/// that streams its samples writes as it takes each.
pub fn write_csv_row<W: Write + ?Sized>(w: &mut W, s: &Sample) -> io::Result<()> {
    let v = csv_values(s);
    write!(w, "{}", exact_time(s.time_s))?;
    for x in &v[1..] {
        write!(w, ",{x}")?;
    }
    writeln!(w)
}

#[cfg(test)]
mod tests {
    use super::exact_time;

    #[test]
    fn the_header_names_every_value() {
        assert_eq!(super::CSV_HEADER.split(',').count(), super::CSV_COLUMNS);
    }

    #[test]
    fn a_csv_reads_back_as_the_samples_it_was_written_from() {
        let a = crate::model::Sample {
            time_s: 0.01,
            engine_speed_rpm: 812.5,
            soc_pct: 50.0,
            slip_rear: -0.02,
            ..Default::default()
        };
        let b = crate::model::Sample { time_s: 0.02, ring_speed_rpm: 1e-300, fuel_used_g: 1.0 / 3.0, ..a };
        let mut buf = Vec::new();
        super::write_csv(&mut buf, &[a, b]).unwrap();
        assert_eq!(super::read_csv(&buf[..]).unwrap(), vec![a, b]);
        // every column to its own field: distinct values come back in place
        let v: [f64; super::CSV_COLUMNS] = core::array::from_fn(|i| i as f64 + 0.5);
        assert_eq!(super::csv_values(&super::from_csv_values(&v)), v);
        // what is wrong is named, with its line
        let text = String::from_utf8(buf).unwrap();
        let nan = text.replacen("812.5", "NaN", 1);
        let e = super::read_csv(nan.as_bytes()).unwrap_err();
        assert_eq!((e.line, e.to_string().contains("engine_speed_rpm is \"NaN\"")), (2, true), "{e}");
        let cut = &text[..text.len() - 8];
        assert_eq!(super::read_csv(cut.as_bytes()).unwrap_err().line, 3);
        assert_eq!(super::read_csv("a,b\n1,2\n".as_bytes()).unwrap_err().line, 1);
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

    /// Samples whose settling speeds differ at every index.
    fn ramp(n: usize) -> Vec<crate::model::Sample> {
        (0..n)
            .map(|i| crate::model::Sample {
                time_s: i as f64 * 0.01,
                engine_speed_rpm: 1000.0 + (i as f64).sqrt(),
                mg_speed_rpm: -(i as f64) * 0.3,
                carrier_speed_rpm: (i % 7) as f64 / 3.0,
                soc_pct: 60.0 - i as f64 * 1e-4,
                ..Default::default()
            })
            .collect()
    }

    /// The means over the last tenth (at least one), as a sum over a slice.
    fn tail_means(v: &[crate::model::Sample]) -> [f64; 3] {
        let tail = &v[v.len() - (v.len() / 10).max(1)..];
        let mean = |f: fn(&crate::model::Sample) -> f64| tail.iter().map(f).sum::<f64>() / tail.len() as f64;
        [mean(|s| s.engine_speed_rpm), mean(|s| s.mg_speed_rpm), mean(|s| s.carrier_speed_rpm)]
    }

    #[test]
    fn a_summary_taken_sample_by_sample_settles_over_the_last_tenth() {
        let plant = crate::Plant::new(crate::VehicleParams::paper());
        for n in [1usize, 2, 9, 10, 11, 19, 20, 1_369, 136_901] {
            let v = ramp(n);
            let mut s = super::Summariser::new(n);
            for x in &v {
                s.push(x);
            }
            let got = s.finish(&plant);
            let want = tail_means(&v);
            // the same bits as the sum over the slice
            assert_eq!(
                [got.settled_engine_speed_rpm, got.settled_mg_speed_rpm, got.settled_carrier_speed_rpm],
                want,
                "{n}"
            );
            assert_eq!((got.soc_start_pct, got.soc_end_pct), (v[0].soc_pct, v[n - 1].soc_pct), "{n}");
        }
    }

    #[test]
    fn a_run_that_ends_early_settles_over_its_own_last_tenth_at_most_a_minute() {
        let plant = crate::Plant::new(crate::VehicleParams::paper());
        let planned = 360_001;
        for reached in [500usize, 60_000, 200_000] {
            let v = ramp(reached);
            let mut s = super::Summariser::new(planned);
            for x in &v {
                s.push(x);
            }
            let got = s.finish(&plant);
            let len = (reached / 10).min(super::EARLY_END_TAIL_SAMPLES);
            let want = tail_means(&v[reached - len * 10..]);
            assert!((got.settled_mg_speed_rpm - want[1]).abs() < 1e-6 * want[1].abs(), "{reached}: {got:?}");
            assert_eq!(s.samples(), reached);
        }
    }
}

/// The figures a run is judged by.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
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
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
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
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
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
    let mut s = Summariser::new(r.samples.len());
    for x in &r.samples {
        s.push(x);
    }
    s.finish(&r.plant)
}

/// The longest tail a run that ended before its planned length settles
/// over: its last 60 s at 10 ms.
pub const EARLY_END_TAIL_SAMPLES: usize = 6_000;

/// A [`Summary`] taken sample by sample, in memory that does not grow with
/// the run (a process that runs for hours keeps no time series): the
/// settled speeds are the means over the last tenth of the samples.
///
/// The tail's start comes from the planned count. A run that ends before
/// it (stopped by a signal) settles over the last tenth of what it
/// reached, at most [`EARLY_END_TAIL_SAMPLES`], kept in a ring.
pub struct Summariser {
    planned: usize,
    seen: usize,
    first: Option<Sample>,
    last: Option<Sample>,
    /// Engine, MG and carrier speed summed over the planned tail, rpm.
    tail_sum_rpm: [f64; 3],
    /// The same speeds of the last samples, for an early end.
    ring: std::collections::VecDeque<[f64; 3]>,
}

/// The speeds a run settles to: engine, MG, carrier, rpm.
fn settling(s: &Sample) -> [f64; 3] {
    [s.engine_speed_rpm, s.mg_speed_rpm, s.carrier_speed_rpm]
}

impl Summariser {
    /// A summary of a run that will give `planned_samples` samples.
    pub fn new(planned_samples: usize) -> Self {
        Summariser {
            planned: planned_samples,
            seen: 0,
            first: None,
            last: None,
            // -0.0: the start of f64's `Sum`, so that the means are the bits
            // a sum over the tail gives
            tail_sum_rpm: [-0.0; 3],
            ring: std::collections::VecDeque::with_capacity(EARLY_END_TAIL_SAMPLES.min(planned_samples)),
        }
    }

    /// The planned tail's first index: the last tenth, at least one sample.
    fn tail_start(n: usize) -> usize {
        n - (n / 10).max(1).min(n)
    }

    /// Takes the next sample.
    pub fn push(&mut self, s: &Sample) {
        let v = settling(s);
        if self.seen >= Self::tail_start(self.planned) {
            for (sum, x) in self.tail_sum_rpm.iter_mut().zip(v) {
                *sum += x;
            }
        }
        if self.ring.len() == EARLY_END_TAIL_SAMPLES {
            self.ring.pop_front();
        }
        self.ring.push_back(v);
        self.first.get_or_insert(*s);
        self.last = Some(*s);
        self.seen += 1;
    }

    /// Samples taken.
    pub fn samples(&self) -> usize {
        self.seen
    }

    /// The last sample taken.
    pub fn last(&self) -> Option<&Sample> {
        self.last.as_ref()
    }

    /// The settled speeds: over the planned tail, or for a run that ended
    /// early over the last tenth of its samples (at most the ring).
    fn settled_rpm(&self) -> [f64; 3] {
        let n = self.seen;
        if n == self.planned {
            let len = (n - Self::tail_start(n)) as f64;
            return self.tail_sum_rpm.map(|sum| sum / len);
        }
        let len = (n / 10).max(1).min(self.ring.len());
        let mut sum = [-0.0f64; 3];
        for v in self.ring.iter().skip(self.ring.len() - len) {
            for (s, x) in sum.iter_mut().zip(v) {
                *s += x;
            }
        }
        sum.map(|s| s / len as f64)
    }

    /// The summary, with the energies of `plant` at the run's end (with no
    /// sample taken, the plant's own stands for the first and last).
    pub fn finish(&self, plant: &Plant) -> Summary {
        let (first, last) = match (self.first, self.last) {
            (Some(f), Some(l)) => (f, l),
            // a run always has its t = 0 sample; without one, the plant's own
            _ => {
                let z = plant.sample();
                (z, z)
            }
        };
        let [engine_rpm, mg_rpm, carrier_rpm] = self.settled_rpm();
        let e = plant.energy();
        let wheel_kwh = e.wheel_drive_j / 3.6e6;
        let fuel = last.fuel_used_g;
        let density = plant.params().engine.fuel_density_g_per_l;
        let sources = e.engine_j.abs() + e.battery_chemical_j.abs();
        Summary {
            settled_engine_speed_rpm: engine_rpm,
            settled_mg_speed_rpm: mg_rpm,
            settled_carrier_speed_rpm: carrier_rpm,
            final_vehicle_speed_kph: last.vehicle_speed_kph,
            soc_start_pct: first.soc_pct,
            soc_end_pct: last.soc_pct,
            fuel_used_g: fuel,
            distance_m: last.distance_m,
            wheel_energy_kwh: wheel_kwh,
            fuel_consumption_g_per_kwh: g_per_kwh(fuel, wheel_kwh),
            mileage_km_per_l: km_per_l(last.distance_m, fuel, density),
            rolled_back: last.distance_m < -MIN_DISTANCE_M,
            energy_residual_rel: if sources > 0.0 { plant.energy_residual_j() / sources } else { 0.0 },
            battery_net_kwh: e.battery_chemical_j / 3.6e6,
            fuel_energy_kwh: fuel / 1000.0 * plant.params().engine.fuel_lower_heating_value_mj_per_kg / 3.6,
            engine_work_kwh: e.engine_j / 3.6e6,
        }
    }
}
