//! Results as data: what the paper's runs and the drive cycles found,
//! computed once where they ran (`hev run all`, `hev cycles`), kept as JSON
//! beside their CSVs ([`RUNS_FILE`], [`CYCLES_FILE`]) and read back by
//! whatever renders them (`hev report --results`). Nothing here draws or
//! formats a page; everything a page shows is here, found by name.
use std::path::{Path, PathBuf};

use hev_ecu::Mode;
use hev_plant::VehicleParams;
use hev_plant::checks;
use hev_plant::model::Sample;
use hev_plant::runs::{CsvError, FuelCorrection, Summary, read_csv, summarise};
use serde::{Deserialize, Serialize, de::DeserializeOwned};

use crate::SimError;
use crate::closed_loop::ClosedLoop;
use crate::cycle_results::{CycleResult, Powertrain};
use crate::scenario::Scenario;

/// The paper's runs' record, in `hev run all`'s folder.
pub const RUNS_FILE: &str = "runs.json";
/// The cycles' record, in `hev cycles`' folder.
pub const CYCLES_FILE: &str = "cycles.json";
/// The records' layout; a record of another is refused.
pub const RESULTS_VERSION: u32 = 2;

/// The paper's Table 2: run, g/kWh, km/L.
pub const PAPER_TABLE2: [(&str, f64, f64); 2] = [("engine-drive", 370.339, 11.676), ("synergy", 313.504, 16.653)];
/// The paper's three runs (Figs. 7-9).
pub const PAPER_RUNS: [&str; 3] = ["engine-drive", "recharge", "synergy"];
/// Fig. 8's run again with the ring-to-sun ratio its MG speed implies.
pub const FIG8_VARIANT: &str = "recharge-xi-2.5";
/// That ratio: Fig. 8's 3850/1100 rpm = 1 + ξ.
pub const FIG8_VARIANT_RATIO: f64 = 2.5;

/// What a record could not give.
#[derive(Debug, thiserror::Error)]
pub enum ResultsError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Not a record (or a damaged one).
    #[error("{path}: not a results record: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// Why.
        source: serde_json::Error,
    },
    /// Written by another layout.
    #[error("{path}: results of layout {found}, this hev reads {expected}: run it again")]
    Version {
        /// The file.
        path: PathBuf,
        /// Its layout.
        found: u32,
        /// Ours.
        expected: u32,
    },
    /// A result a page needs is not in the record.
    #[error("{path}: no {what}; {hint}")]
    Missing {
        /// The record.
        path: PathBuf,
        /// What is missing.
        what: String,
        /// The command that writes it.
        hint: &'static str,
    },
    /// A run's samples could not be read.
    #[error("{path}: {source}")]
    Csv {
        /// The CSV.
        path: PathBuf,
        /// Where and why.
        source: CsvError,
    },
    /// A mode name no ECU has.
    #[error("{path}: mode {name:?} at {time_s} s is not one of the ECU's")]
    Mode {
        /// The record.
        path: PathBuf,
        /// The name.
        name: String,
        /// When.
        time_s: f64,
    },
}

/// What prices battery energy in fuel for one vehicle (SAE J1711's
/// correction): computed once per vehicle, used for every run of it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FuelBasis {
    /// Steady Charging's fuel-to-battery efficiency (a 4,000-step run:
    /// [`crate::open_loop::charge_path_efficiency`]).
    pub charge_path_efficiency: f64,
    /// For litres.
    pub fuel_density_g_per_l: f64,
    /// For the fuel's energy.
    pub fuel_lower_heating_value_mj_per_kg: f64,
}

impl FuelBasis {
    /// The vehicle's.
    pub fn of(params: &VehicleParams) -> Result<Self, hev_plant::StepError> {
        Ok(FuelBasis {
            charge_path_efficiency: crate::open_loop::charge_path_efficiency(params)?,
            fuel_density_g_per_l: params.engine.fuel_density_g_per_l,
            fuel_lower_heating_value_mj_per_kg: params.engine.fuel_lower_heating_value_mj_per_kg,
        })
    }

    /// A run's fuel corrected for its net battery energy.
    pub fn correct(&self, s: &Summary) -> FuelCorrection {
        s.corrected(self.charge_path_efficiency, self.fuel_density_g_per_l, self.fuel_lower_heating_value_mj_per_kg)
    }
}

/// The ECU's mode from a time on (a run's modes, as changes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModeChange {
    /// When, s.
    pub time_s: f64,
    /// The mode's DBC name.
    pub mode: String,
}

/// A run's modes per sample, as the changes.
pub fn mode_changes(samples: &[Sample], modes: &[Mode]) -> Vec<ModeChange> {
    let mut out: Vec<ModeChange> = Vec::new();
    for (x, m) in samples.iter().zip(modes) {
        if out.last().is_none_or(|c| c.mode != m.name()) {
            out.push(ModeChange { time_s: x.time_s, mode: m.name().to_string() });
        }
    }
    out
}

/// A run's time series: its samples and the ECU's mode at each.
pub struct Series {
    /// Every 10 ms.
    pub samples: Vec<Sample>,
    /// The ECU's mode at each sample.
    pub modes: Vec<Mode>,
}

impl Series {
    /// A record's series: its samples CSV (in `dir`) and its mode changes.
    pub fn load(dir: &Path, csv: &str, changes: &[ModeChange]) -> Result<Self, ResultsError> {
        let path = dir.join(csv);
        if !csv.ends_with(".csv") {
            let what = if csv.is_empty() {
                "time series (written with --series none)".into()
            } else {
                format!("CSV time series ({csv} is not one)")
            };
            return Err(ResultsError::Missing { path, what, hint: SERIES_HINT });
        }
        let f = std::fs::File::open(&path).map_err(|source| ResultsError::Io { path: path.clone(), source })?;
        let samples =
            read_csv(std::io::BufReader::new(f)).map_err(|source| ResultsError::Csv { path: path.clone(), source })?;
        let mut parsed = Vec::with_capacity(changes.len());
        for c in changes {
            let m = Mode::from_name(&c.mode).ok_or_else(|| ResultsError::Mode {
                path: path.clone(),
                name: c.mode.clone(),
                time_s: c.time_s,
            })?;
            parsed.push((c.time_s, m));
        }
        // each sample in the last mode that began at or before it (to within
        // the CSV's microseconds)
        let mut k = 0;
        let modes = samples
            .iter()
            .map(|x| {
                while k + 1 < parsed.len() && parsed[k + 1].0 <= x.time_s + 5e-7 {
                    k += 1;
                }
                parsed.get(k).map_or(Mode::Startup, |p| p.1)
            })
            .collect();
        Ok(Series { samples, modes })
    }
}

/// One closed-loop run of the paper's: what it found and where its samples are.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    /// The run ([`PAPER_RUNS`], [`FIG8_VARIANT`]).
    pub name: String,
    /// Its samples' CSV, beside the record.
    pub samples_csv: String,
    /// The PSD's ratio it ran with.
    pub ring_to_sun_ratio: f64,
    /// Settled values, fuel, energy books.
    pub summary: Summary,
    /// Its fuel corrected for the battery (the record's [`FuelBasis`]).
    pub corrected: FuelCorrection,
    /// The ECU's modes.
    pub modes: Vec<ModeChange>,
}

impl RunRecord {
    /// The record of a run whose samples went to `samples_csv`.
    pub fn of(name: &str, samples_csv: &str, r: &ClosedLoop, basis: &FuelBasis) -> Self {
        let summary = summarise(&r.result);
        RunRecord {
            name: name.to_string(),
            samples_csv: samples_csv.to_string(),
            ring_to_sun_ratio: r.result.plant.params().psd.ring_to_sun_ratio,
            corrected: basis.correct(&summary),
            summary,
            modes: mode_changes(&r.result.samples, &r.modes),
        }
    }
}

/// Whether a check passed, failed, or holds by construction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Verdict {
    /// Within its tolerance.
    #[serde(rename = "PASS")]
    Pass,
    /// Outside it.
    #[serde(rename = "FAIL")]
    Fail,
    /// Holds by construction: shown, validates nothing.
    #[serde(rename = "identity")]
    Identity,
}

impl Verdict {
    /// As the tables print it.
    pub fn name(self) -> &'static str {
        match self {
            Verdict::Pass => "PASS",
            Verdict::Fail => "FAIL",
            Verdict::Identity => "identity",
        }
    }
}

/// One analytical check of the runs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Check {
    /// What is checked.
    pub name: String,
    /// Closed form (or the bound).
    pub expected: String,
    /// Simulated.
    pub simulated: String,
    /// Error.
    pub error: String,
    /// Largest accepted error, or "identity".
    pub tolerance: String,
    /// The verdict.
    pub verdict: Verdict,
}

fn identity(name: String, expected: String, simulated: String, error: String) -> Check {
    Check { name, expected, simulated, error, tolerance: "identity".into(), verdict: Verdict::Identity }
}

/// The checks of the runs: the identities (eq. 7 at every sample, eq. 2
/// across SOC, the booked energy residual), shown as such, then the audit's
/// checks that could fail (`hev audit`).
pub fn checks(params: &VehicleParams, runs: &[(&RunRecord, &ClosedLoop)]) -> Result<Vec<Check>, SimError> {
    let mut rows = Vec::new();
    for (rec, r) in runs {
        let e = checks::eq7_max_rel_error(&r.result.samples, rec.ring_to_sun_ratio);
        rows.push(identity(
            format!(
                "eq. (7), {}: (1+ξ)ω_c = ω_s + ξω_r at every sample (the sun's speed is eliminated by it)",
                rec.name
            ),
            "0".into(),
            format!("max residual {e:.1e}"),
            format!("{e:.1e}"),
        ));
    }
    if let Some((_, syn)) = runs.iter().find(|(rec, _)| rec.name == "synergy") {
        let e2 = checks::eq2_max_error_v(params, &syn.result.samples);
        rows.push(identity(
            "eq. (2): terminal voltage across SOC (synergy run; the model's own formula)".into(),
            "V_o(1 − α(1−x)/(1 − β(1−x))) − R·I".into(),
            format!("max deviation {e2:.4} V"),
            format!("{e2:.1e} V"),
        ));
    }
    for (rec, _) in runs.iter().filter(|(rec, _)| rec.name != FIG8_VARIANT) {
        let s = rec.summary.energy_residual_rel;
        rows.push(identity(
            format!("booked energy residual, {} (sums the solve's own forces)", rec.name),
            "sources = Δstored + losses".into(),
            format!("residual {s:.1e} of the sources"),
            format!("{:.1e}", s.abs()),
        ));
    }
    for a in hev_plant::audit::all(params).map_err(|source| SimError::Plant { t_ms: 0, source })? {
        rows.push(Check {
            name: a.name.into(),
            expected: format!("{:.4}", a.expected),
            simulated: format!("{:.4}", a.simulated),
            error: format!("{:.2e}", (a.simulated - a.expected).abs()),
            tolerance: format!("{:.2e}: {}", a.tolerance, a.reason),
            verdict: if a.pass { Verdict::Pass } else { Verdict::Fail },
        });
    }
    Ok(rows)
}

/// Fig. 8's variant: the recharge run with ξ = 2.5.
pub fn fig8_variant(params: &VehicleParams) -> Result<(Scenario, VehicleParams), SimError> {
    let mut p = params.clone();
    p.psd.ring_to_sun_ratio = FIG8_VARIANT_RATIO;
    let mut sc = Scenario::load("recharge")?;
    sc.name = FIG8_VARIANT.to_string();
    Ok((sc, p))
}

/// One row of Table 2: the paper's figures beside the rig's.
#[derive(Clone, Debug, PartialEq)]
pub struct Table2Row {
    /// The run.
    pub run: &'static str,
    /// The paper's g/kWh.
    pub paper_g_per_kwh: f64,
    /// The paper's km/L.
    pub paper_km_per_l: f64,
    /// The rig's, raw.
    pub g_per_kwh: Option<f64>,
    /// The rig's, raw.
    pub km_per_l: Option<f64>,
    /// The rig's, corrected for the battery.
    pub corrected_g_per_kwh: Option<f64>,
    /// The rig's, corrected.
    pub corrected_km_per_l: Option<f64>,
    /// Net energy drawn from the battery, kJ.
    pub battery_net_kj: f64,
}

/// The paper's runs: what `hev run all` found, in [`RUNS_FILE`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PaperResults {
    /// [`RESULTS_VERSION`].
    pub version: u32,
    /// The vehicle the runs drove (its file with the overrides).
    pub vehicle: VehicleParams,
    /// The vehicle's fuel basis.
    pub basis: FuelBasis,
    /// [`PAPER_RUNS`] and [`FIG8_VARIANT`].
    pub runs: Vec<RunRecord>,
    /// The analytical checks.
    pub checks: Vec<Check>,
}

const SERIES_HINT: &str = "the report reads the CSVs `hev run` and `hev cycles` write with --series csv (the default)";
const RUNS_HINT: &str = "`hev run all --out DIR` writes every run the report needs";
const CYCLES_HINT: &str = "`hev cycles udds hwfet --out DIR` writes the cycles the report needs";

impl PaperResults {
    /// A run by name.
    pub fn run(&self, name: &str) -> Option<&RunRecord> {
        self.runs.iter().find(|r| r.name == name)
    }

    /// Every run the report shows, or which one is missing.
    pub fn complete(&self, path: &Path) -> Result<(), ResultsError> {
        for name in PAPER_RUNS.iter().chain([&FIG8_VARIANT]) {
            if self.run(name).is_none() {
                return Err(ResultsError::Missing { path: path.into(), what: format!("run {name}"), hint: RUNS_HINT });
            }
        }
        Ok(())
    }

    /// Table 2, by run name.
    pub fn table2(&self) -> Vec<Table2Row> {
        PAPER_TABLE2
            .iter()
            .filter_map(|(run, pg, pk)| {
                let r = self.run(run)?;
                Some(Table2Row {
                    run,
                    paper_g_per_kwh: *pg,
                    paper_km_per_l: *pk,
                    g_per_kwh: r.summary.fuel_consumption_g_per_kwh,
                    km_per_l: r.summary.mileage_km_per_l,
                    corrected_g_per_kwh: r.corrected.fuel_consumption_g_per_kwh,
                    corrected_km_per_l: r.corrected.mileage_km_per_l,
                    battery_net_kj: r.summary.battery_net_kwh * 3600.0,
                })
            })
            .collect()
    }

    /// Fig. 8's MG speed with the appendix's ξ and with [`FIG8_VARIANT_RATIO`].
    pub fn fig8_mg_rpm(&self) -> Option<(f64, f64)> {
        Some((self.run("recharge")?.summary.settled_mg_speed_rpm, self.run(FIG8_VARIANT)?.summary.settled_mg_speed_rpm))
    }

    /// Reads a record ([`load`]) with every run the report shows.
    pub fn load(path: &Path) -> Result<Self, ResultsError> {
        let r: PaperResults = load(path, RUNS_HINT)?;
        r.complete(path)?;
        Ok(r)
    }
}

/// One car on one cycle, and where its samples are.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CycleRecord {
    /// The figures.
    pub result: CycleResult,
    /// Its samples' CSV, beside the record.
    pub samples_csv: String,
    /// The ECU's modes.
    pub modes: Vec<ModeChange>,
}

/// What `hev cycles` found, in [`CYCLES_FILE`].
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CycleResults {
    /// [`RESULTS_VERSION`].
    pub version: u32,
    /// The vehicle the runs drove (its file with the overrides).
    pub vehicle: VehicleParams,
    /// The vehicle's fuel basis.
    pub basis: FuelBasis,
    /// SOC at each run's start, %.
    pub initial_soc_pct: f64,
    /// Every car on every cycle.
    pub runs: Vec<CycleRecord>,
}

impl CycleResults {
    /// The figures, in run order.
    pub fn results(&self) -> Vec<CycleResult> {
        self.runs.iter().map(|r| r.result.clone()).collect()
    }

    /// A car on a cycle, or which is missing.
    pub fn find(&self, path: &Path, cycle: &str, p: Powertrain) -> Result<&CycleRecord, ResultsError> {
        self.runs.iter().find(|r| r.result.cycle == cycle && r.result.powertrain == p).ok_or_else(|| {
            ResultsError::Missing {
                path: path.into(),
                what: format!("{cycle} run of the {} car", p.name()),
                hint: CYCLES_HINT,
            }
        })
    }

    /// Reads a record ([`load`]).
    pub fn load(path: &Path) -> Result<Self, ResultsError> {
        load(path, CYCLES_HINT)
    }
}

/// Writes a record as JSON.
pub fn save<T: Serialize>(path: &Path, value: &T) -> Result<(), ResultsError> {
    let text =
        serde_json::to_string_pretty(value).map_err(|source| ResultsError::Json { path: path.into(), source })?;
    std::fs::write(path, text + "\n").map_err(|source| ResultsError::Io { path: path.into(), source })
}

/// Reads a record, refusing one of another layout.
fn load<T: DeserializeOwned>(path: &Path, hint: &'static str) -> Result<T, ResultsError> {
    let text = std::fs::read_to_string(path).map_err(|source| match source.kind() {
        std::io::ErrorKind::NotFound => ResultsError::Missing { path: path.into(), what: "such file".into(), hint },
        _ => ResultsError::Io { path: path.into(), source },
    })?;
    // the layout first, so that an old record says so rather than what field it lacks
    #[derive(Deserialize)]
    struct Layout {
        version: u32,
    }
    let found = serde_json::from_str::<Layout>(&text)
        .map_err(|source| ResultsError::Json { path: path.into(), source })?
        .version;
    if found != RESULTS_VERSION {
        return Err(ResultsError::Version { path: path.into(), found, expected: RESULTS_VERSION });
    }
    serde_json::from_str(&text).map_err(|source| ResultsError::Json { path: path.into(), source })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_read_back_per_sample_from_their_changes() {
        let samples: Vec<Sample> = (0..6).map(|k| Sample { time_s: 0.01 * k as f64, ..Default::default() }).collect();
        let modes = [Mode::Startup, Mode::Startup, Mode::IceOnly, Mode::IceOnly, Mode::Synergy, Mode::IceOnly];
        let changes = mode_changes(&samples, &modes);
        assert_eq!(changes.len(), 4);
        let dir = std::env::temp_dir().join(format!("hev-results-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = std::fs::File::create(dir.join("x.csv")).unwrap();
        hev_plant::runs::write_csv(f, &samples).unwrap();
        let s = Series::load(&dir, "x.csv", &changes).unwrap();
        assert_eq!(s.modes, modes);
        // a mode no ECU has is named, with its time
        let bad = [ModeChange { time_s: 0.0, mode: "WARP".into() }];
        let e = Series::load(&dir, "x.csv", &bad).err().unwrap().to_string();
        assert!(e.contains("\"WARP\" at 0 s"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_record_of_another_layout_says_so() {
        let dir = std::env::temp_dir().join(format!("hev-results-v-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join(RUNS_FILE);
        std::fs::write(&p, "{\"version\": 0, \"runs\": []}").unwrap();
        let e = PaperResults::load(&p).unwrap_err().to_string();
        assert!(e.contains("layout 0") && e.contains("run it again"), "{e}");
        std::fs::remove_file(&p).unwrap();
        let e = PaperResults::load(&p).unwrap_err().to_string();
        assert!(e.contains("runs.json: no such file; `hev run all --out DIR`"), "{e}");
        std::fs::write(&p, "not json").unwrap();
        assert!(PaperResults::load(&p).unwrap_err().to_string().contains("not a results record"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
