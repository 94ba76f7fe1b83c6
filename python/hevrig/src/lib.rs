//! `hevrig._native`: the rig's Rust crates seen from Python (PyO3, abi3).
//!
//! A thin layer: plain values in and out (strings, lists, bytes, JSON for
//! structured records), errors as the exceptions of `hevrig`. The Python
//! package (`python/hevrig/hevrig`) builds the dataframes and the Dask
//! sweep on top. Every run releases the interpreter (`Python::detach`), so
//! threads and local sweeps run in parallel.
use std::path::{Path, PathBuf};

use hev_protocol::{MESSAGES, e2e};
use hev_sim::trace::{TraceDecoder, Value};
use hev_sweep::{Row, RunError, RunSpec, SweepSpec};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyBytes;

create_exception!(_native, HevError, PyException, "Any error of the rig.");
create_exception!(
    _native,
    ParameterError,
    HevError,
    "A vehicle, calibration or scenario key that does not exist, or a value it refuses; the message names the key."
);
create_exception!(_native, ScenarioError, HevError, "A scenario or drive cycle that did not load; names the file.");
create_exception!(_native, SimulationError, HevError, "The simulation refused a step (a NaN, a diverging state).");
create_exception!(_native, TraceError, HevError, "A CAN trace that cannot be read; names the file and line.");
create_exception!(_native, SweepError, HevError, "A sweep file or table that cannot be used; names the file.");
create_exception!(_native, E2eError, HevError, "A frame that fails the E2E check, or that cannot be protected.");

fn run_error(e: RunError) -> PyErr {
    match e {
        RunError::Parameter(m) => ParameterError::new_err(m),
        RunError::Scenario(m) => ScenarioError::new_err(m),
        RunError::Simulation(m) => SimulationError::new_err(m),
    }
}

fn run_spec(scenario: &str, sets: Vec<(String, String)>, vehicle: Option<PathBuf>) -> PyResult<RunSpec> {
    for (k, _) in &sets {
        if !hev_sweep::run::key_exists(k) {
            return Err(ParameterError::new_err(format!(
                "{k}: no such key (a vehicle file's section.key, calibration.<field> or scenario.<field>)"
            )));
        }
    }
    Ok(RunSpec::new(scenario, vehicle, sets))
}

/// The package's version (the rig's crates').
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

/// A run for Python: (summary JSON, CSV column names, one buffer of
/// native-endian f64 per column (none without a time series), the sample
/// count). Buffers, not lists: a
/// list is a Python float object per value (3.3 M on UDDS, most of the
/// run's time); numpy reads a buffer as it is.
type RunOutput<'py> = (String, Vec<&'static str>, Vec<Bound<'py, PyBytes>>, usize);

/// A sweep's plan for Python: (parameter columns, (key, run JSON) per run).
type Plan = (Vec<String>, Vec<(String, String)>);

/// Runs a scenario closed loop (ECU + plant on the in-process bus).
/// Returns (summary JSON, CSV column names, one f64 buffer per column, the
/// sample count).
#[pyfunction]
#[pyo3(signature = (scenario, sets, vehicle=None, step_ms=None, sample_ms=Some(10)))]
fn run<'py>(
    py: Python<'py>,
    scenario: &str,
    sets: Vec<(String, String)>,
    vehicle: Option<PathBuf>,
    step_ms: Option<u64>,
    sample_ms: Option<u64>,
) -> PyResult<RunOutput<'py>> {
    // the samples are the ECU's 10 ms ticks: every k-th of them, or none
    let every = match sample_ms {
        None => None,
        Some(ms) if ms > 0 && ms.is_multiple_of(10) => Some(usize::try_from(ms / 10).unwrap_or(usize::MAX)),
        Some(ms) => {
            return Err(ParameterError::new_err(format!(
                "sample_ms={ms}: the samples are the ECU's 10 ms ticks; give a multiple of 10, or None for no time series"
            )));
        }
    };
    let spec = RunSpec { step_ms, ..run_spec(scenario, sets, vehicle)? };
    let outcome = py.detach(|| hev_sweep::run_one(&spec)).map_err(run_error)?;
    let mut summary = serde_json::Map::new();
    summary.insert("key".into(), spec.key().into());
    summary.insert("scenario".into(), spec.scenario.clone().into());
    for (name, v) in hev_sweep::METRICS.iter().zip(&outcome.metrics) {
        summary.insert((*name).into(), v.map_or(serde_json::Value::Null, serde_json::Value::from));
    }
    summary.insert("mode_sequence".into(), outcome.mode_sequence.clone().into());
    let names: Vec<&'static str> = hev_plant::runs::CSV_HEADER.split(',').collect();
    let samples = &outcome.closed_loop.result.samples;
    let Some(every) = every else {
        return Ok((serde_json::Value::Object(summary).to_string(), names, Vec::new(), 0));
    };
    let rows = samples.len().div_ceil(every);
    let mut columns = vec![Vec::with_capacity(rows * 8); names.len()];
    for s in samples.iter().step_by(every) {
        for (c, v) in columns.iter_mut().zip(hev_plant::runs::csv_values(s)) {
            c.extend_from_slice(&v.to_ne_bytes());
        }
    }
    let buffers = columns.iter().map(|c| PyBytes::new(py, c)).collect();
    Ok((serde_json::Value::Object(summary).to_string(), names, buffers, rows))
}

/// Loads and checks a vehicle (a file, or the paper's) with overrides;
/// returns it as JSON.
#[pyfunction]
#[pyo3(signature = (path, sets))]
fn vehicle_json(path: Option<PathBuf>, sets: Vec<(String, String)>) -> PyResult<String> {
    let sets: Vec<String> = sets.into_iter().map(|(k, v)| format!("{k}={v}")).collect();
    let p =
        hev_plant::load::load_vehicle(path.as_deref(), &sets).map_err(|e| ParameterError::new_err(e.to_string()))?;
    serde_json::to_string(&p).map_err(|e| HevError::new_err(e.to_string()))
}

/// A decoded trace, column by column: (numeric columns, text columns), each
/// a list of (name, values with None where a frame has no such signal).
type DecodedColumns = (Vec<(String, Vec<Option<f64>>)>, Vec<(String, Vec<Option<String>>)>);

/// Decodes a candump trace with the DBC: one row per frame.
#[pyfunction]
fn decode(py: Python<'_>, path: PathBuf) -> PyResult<DecodedColumns> {
    py.detach(|| decode_trace(&path)).map_err(TraceError::new_err)
}

fn decode_trace(path: &Path) -> Result<DecodedColumns, String> {
    use std::collections::BTreeMap;
    let text = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let text = String::from_utf8(text).map_err(|_| format!("{}: not UTF-8 text", path.display()))?;
    let mut time = Vec::new();
    let mut can_id = Vec::new();
    let mut channel = Vec::new();
    let mut message = Vec::new();
    let mut e2e_error = Vec::new();
    let mut numeric: BTreeMap<&'static str, Vec<Option<f64>>> = BTreeMap::new();
    let mut choices: BTreeMap<&'static str, Vec<Option<String>>> = BTreeMap::new();
    let mut decoder = TraceDecoder::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let f = hev_sim::candump::parse_line(line).map_err(|e| format!("{}:{}: {e}", path.display(), i + 1))?;
        let row = time.len();
        time.push(Some(f.time_us as f64 / 1e6));
        can_id.push(Some(f64::from(f.id)));
        channel.push(Some(f.channel.clone()));
        match decoder.decode(f.id, f.extended, &f.data).ok() {
            Some(d) => {
                message.push(Some(d.spec().name.to_string()));
                e2e_error.push(d.e2e.and_then(|r| r.err()).map(|e| e.to_string()));
                for (s, v) in d.signals() {
                    if !s.choices.is_empty() || matches!(v, Value::Choice(_)) {
                        let col = choices.entry(s.name).or_default();
                        col.resize(row, None);
                        col.push(Some(match v {
                            Value::Choice(name) => name.to_string(),
                            Value::Physical(_) => s.get_raw(d.msg.as_bytes()).to_string(),
                        }));
                    } else {
                        let col = numeric.entry(s.name).or_default();
                        col.resize(row, None);
                        col.push(Some(s.get_physical(d.msg.as_bytes())));
                    }
                }
            }
            None => {
                // Not in the DBC (or not decodable): the frame is kept, unnamed.
                message.push(None);
                e2e_error.push(None);
            }
        }
    }
    let n = time.len();
    let mut nums = vec![("time_s".to_string(), time), ("can_id".to_string(), can_id)];
    for (name, mut col) in numeric {
        col.resize(n, None);
        nums.push((name.to_string(), col));
    }
    let mut texts =
        vec![("channel".to_string(), channel), ("message".to_string(), message), ("e2e_error".to_string(), e2e_error)];
    for (name, mut col) in choices {
        col.resize(n, None);
        texts.push((name.to_string(), col));
    }
    Ok((nums, texts))
}

fn e2e_config(can_id: u32) -> PyResult<(&'static hev_protocol::MessageSpec, e2e::E2eConfig)> {
    let spec = MESSAGES
        .iter()
        .find(|m| u32::from(m.id) == can_id)
        .ok_or_else(|| E2eError::new_err(format!("0x{can_id:03X} is not a message of the DBC")))?;
    let c = spec.e2e.ok_or_else(|| E2eError::new_err(format!("{} (0x{can_id:03X}) carries no E2E", spec.name)))?;
    Ok((spec, c))
}

fn payload(spec: &hev_protocol::MessageSpec, data: &[u8]) -> PyResult<[u8; 8]> {
    <[u8; 8]>::try_from(data).map_err(|_| {
        E2eError::new_err(format!("{}: Profile 11 protects 8-byte frames, not {} bytes", spec.name, data.len()))
    })
}

/// The payload with `counter` (mod 15) and the CRC of the message's
/// `E2EDataId` (AUTOSAR E2E Profile 11, as the ECU checks it).
#[pyfunction]
fn protect(can_id: u32, counter: u8, data: &[u8]) -> PyResult<Vec<u8>> {
    let (spec, c) = e2e_config(can_id)?;
    let mut p = payload(spec, data)?;
    e2e::protect(c.data_id, counter % 15, &mut p);
    Ok(p.to_vec())
}

/// The alive counter of a frame whose CRC is right; raises E2eError otherwise.
#[pyfunction]
fn check(can_id: u32, data: &[u8]) -> PyResult<u8> {
    let (spec, c) = e2e_config(can_id)?;
    let p = payload(spec, data)?;
    let computed = e2e::p11_crc(c.data_id, &p);
    if computed != p[0] {
        return Err(E2eError::new_err(format!(
            "{}: CRC 0x{:02X} in the frame, 0x{computed:02X} computed",
            spec.name, p[0]
        )));
    }
    let counter = p[1] & 0x0F;
    if counter == 15 {
        return Err(E2eError::new_err(format!("{}: counter 15 is not a Profile 11 value", spec.name)));
    }
    Ok(counter)
}

/// A sweep file's plan: (parameter columns, each run as JSON with its key).
#[pyfunction]
fn sweep_plan(path: PathBuf) -> PyResult<Plan> {
    let spec = SweepSpec::load(&path).map_err(|e| SweepError::new_err(e.to_string()))?;
    let runs = spec
        .runs()
        .iter()
        .map(|r| serde_json::to_string(r).map(|j| (r.key(), j)))
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| HevError::new_err(e.to_string()))?;
    Ok((spec.swept_keys(), runs))
}

/// One run of a sweep (its JSON from `sweep_plan`) as a row's JSON; a run
/// that fails is a row with its error.
#[pyfunction]
fn run_row(py: Python<'_>, run_json: &str, columns: Vec<String>) -> PyResult<String> {
    let spec: RunSpec = serde_json::from_str(run_json).map_err(|e| SweepError::new_err(format!("a run: {e}")))?;
    let row = py.detach(|| hev_sweep::run::row(&spec, &columns));
    serde_json::to_string(&row).map_err(|e| HevError::new_err(e.to_string()))
}

/// Runs a sweep file on this machine (rayon, `jobs` threads, 0 = all
/// cores) into the table `out`, keeping the rows already there. Returns
/// (kept, ran, failed).
#[pyfunction]
fn sweep_local(py: Python<'_>, path: PathBuf, out: PathBuf, jobs: usize) -> PyResult<(usize, usize, usize)> {
    let spec = SweepSpec::load(&path).map_err(|e| SweepError::new_err(e.to_string()))?;
    let done = py
        .detach(|| hev_sweep::run_local(&spec, &out, jobs, std::time::Duration::from_secs(5), |_, _| {}))
        .map_err(|e| SweepError::new_err(e.to_string()))?;
    Ok((done.kept, done.ran, done.failed))
}

/// The rows of a table (JSON each); the plan's columns must match.
#[pyfunction]
fn read_table(path: PathBuf, columns: Vec<String>) -> PyResult<Vec<String>> {
    let rows = hev_sweep::table::read(&path, &columns).map_err(|e| SweepError::new_err(e.to_string()))?;
    rows.iter().map(|r| serde_json::to_string(r).map_err(|e| HevError::new_err(e.to_string()))).collect()
}

/// Writes rows (JSON each) as the table `out`, one per key, in the order of
/// `keys` (the plan) and then any others.
#[pyfunction]
fn write_table(path: PathBuf, columns: Vec<String>, keys: Vec<String>, rows: Vec<String>) -> PyResult<()> {
    let rows: Vec<Row> = rows
        .iter()
        .map(|j| serde_json::from_str(j))
        .collect::<Result<_, _>>()
        .map_err(|e| SweepError::new_err(format!("a row: {e}")))?;
    let ordered = hev_sweep::in_key_order(&keys, rows);
    hev_sweep::table::write(&path, &columns, &ordered).map_err(|e| SweepError::new_err(e.to_string()))
}

/// The summary figures of a row, in column order.
#[pyfunction]
fn metrics() -> Vec<&'static str> {
    hev_sweep::METRICS.to_vec()
}

/// The DBC's messages: (name, CAN ID, E2E data ID or None).
#[pyfunction]
fn messages() -> Vec<(&'static str, u16, Option<u16>)> {
    MESSAGES.iter().map(|m| (m.name, m.id, m.e2e.map(|c| c.data_id))).collect()
}

/// The ECU's data identifiers (`dbc/diagnostics.toml`, as the ECU's own
/// table): (id, name, type, length, group, writable, unit, min, max, value
/// names, text).
#[pyfunction]
#[allow(clippy::type_complexity)]
fn dids() -> Vec<(
    u16,
    &'static str,
    &'static str,
    u16,
    &'static str,
    bool,
    &'static str,
    Option<f64>,
    Option<f64>,
    Vec<&'static str>,
    &'static str,
)> {
    use hev_ecu::diag::{DIDS, DidGroup, DidType};
    DIDS.iter()
        .map(|d| {
            let ty = match d.ty {
                DidType::U8 => "u8",
                DidType::U16 => "u16",
                DidType::U32 => "u32",
                DidType::F32 => "f32",
                DidType::Ascii => "ascii",
                DidType::Bytes => "bytes",
            };
            let group = match d.group {
                DidGroup::Identification => "identification",
                DidGroup::Live => "live",
                DidGroup::Calibration => "calibration",
            };
            (d.id, d.name, ty, d.len, group, d.writable, d.unit, d.min, d.max, d.values.to_vec(), d.text)
        })
        .collect()
}

/// The ECU's DTCs: (three-byte number, SAE J2012 code, name, text).
#[pyfunction]
fn dtcs() -> Vec<(u32, &'static str, String, &'static str)> {
    hev_ecu::diag::DTCS.iter().map(|d| (d.number, d.code, format!("{:?}", d.dtc), d.text)).collect()
}

/// The bench's SecurityAccess secret (level 1): the key is the CRC-32 of
/// the secret and the seed.
#[pyfunction]
fn bench_secret() -> Vec<u8> {
    hev_ecu::uds::BENCH_SECRET.to_vec()
}

fn key16(key: &[u8]) -> PyResult<hev_protocol::secoc::Key> {
    key.try_into().map_err(|_| ParameterError::new_err(format!("an AES-128 key is 16 bytes, not {}", key.len())))
}

/// AES-128 CMAC (RFC 4493) of `message`: the primitive SecOC's
/// authenticator truncates (for checking against another implementation).
#[pyfunction]
fn aes_cmac<'py>(py: Python<'py>, key: &[u8], message: &[u8]) -> PyResult<Bound<'py, PyBytes>> {
    use hev_protocol::secoc::SecOcKey;
    // the rig's own CMAC (hev_protocol::secoc, RFC 4493), the one its nodes run
    Ok(PyBytes::new(py, &key16(key)?.cmac(&[message])))
}

/// The SecOC secured PDU (profile 1) of `authentic` under `data_id` with
/// the freshness value (trip, reset, message counters): the payload, the
/// freshness value's low byte, the CMAC's leftmost 3 bytes.
#[pyfunction]
fn secoc_secure<'py>(
    py: Python<'py>,
    key: &[u8],
    data_id: u16,
    trip: u16,
    reset: u32,
    message: u32,
    authentic: &[u8],
) -> PyResult<Bound<'py, PyBytes>> {
    use hev_protocol::secoc::{Freshness, MESSAGE_MAX, RESET_MAX, secure_with};
    if reset > RESET_MAX || message > MESSAGE_MAX {
        return Err(ParameterError::new_err(format!(
            "reset {reset} (at most {RESET_MAX}) or message {message} (at most {MESSAGE_MAX}) out of range"
        )));
    }
    let s = secure_with(&key16(key)?, data_id, Freshness { trip, reset, message }, authentic)
        .map_err(|e| ParameterError::new_err(format!("{e:?}")))?;
    Ok(PyBytes::new(py, s.as_bytes()))
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("HevError", py.get_type::<HevError>())?;
    m.add("ParameterError", py.get_type::<ParameterError>())?;
    m.add("ScenarioError", py.get_type::<ScenarioError>())?;
    m.add("SimulationError", py.get_type::<SimulationError>())?;
    m.add("TraceError", py.get_type::<TraceError>())?;
    m.add("SweepError", py.get_type::<SweepError>())?;
    m.add("E2eError", py.get_type::<E2eError>())?;
    for f in [
        wrap_pyfunction!(version, m)?,
        wrap_pyfunction!(run, m)?,
        wrap_pyfunction!(vehicle_json, m)?,
        wrap_pyfunction!(decode, m)?,
        wrap_pyfunction!(protect, m)?,
        wrap_pyfunction!(check, m)?,
        wrap_pyfunction!(sweep_plan, m)?,
        wrap_pyfunction!(run_row, m)?,
        wrap_pyfunction!(sweep_local, m)?,
        wrap_pyfunction!(read_table, m)?,
        wrap_pyfunction!(write_table, m)?,
        wrap_pyfunction!(metrics, m)?,
        wrap_pyfunction!(messages, m)?,
        wrap_pyfunction!(dids, m)?,
        wrap_pyfunction!(dtcs, m)?,
        wrap_pyfunction!(bench_secret, m)?,
        wrap_pyfunction!(aes_cmac, m)?,
        wrap_pyfunction!(secoc_secure, m)?,
    ] {
        m.add_function(f)?;
    }
    Ok(())
}
