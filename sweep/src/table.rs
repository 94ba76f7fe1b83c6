//! A sweep's table: one row per run, as Parquet (readable by polars,
//! pandas, pyarrow, DuckDB, Spark).
//!
//! Columns, in order: `key` (string), `scenario` (string), one DOUBLE per
//! swept key (named by the key), `error` (string, null when the run ran),
//! each of [`METRICS`] (DOUBLE, null where it does not apply), and
//! `mode_sequence` (string). Written to a temporary file beside `out` and
//! renamed over it, so a reader (or an interrupted sweep) never sees half
//! a table.
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use parquet::basic::{LogicalType, Repetition, Type as PhysicalType};
use parquet::data_type::{ByteArray, ByteArrayType, DoubleType};
use parquet::file::properties::WriterProperties;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::writer::SerializedFileWriter;
use parquet::record::Field;
use parquet::schema::types::Type;

use crate::run::{METRICS, Row};

/// Why a table could not be written or read; names the file.
#[derive(Debug, thiserror::Error)]
pub enum TableError {
    /// Parquet's or the file system's error.
    #[error("{path}: {message}")]
    File {
        /// The table.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The table's columns are not this sweep's.
    #[error(
        "{path}: written by another sweep (its parameter columns are {found:?}, this sweep's {expected:?}): give another output file"
    )]
    OtherSweep {
        /// The table.
        path: PathBuf,
        /// Its parameter columns.
        found: Vec<String>,
        /// This sweep's.
        expected: Vec<String>,
    },
    /// The thread pool could not start.
    #[error("threads: {0}")]
    Threads(String),
}

fn file_error(path: &Path, e: impl std::fmt::Display) -> TableError {
    TableError::File { path: path.to_path_buf(), message: e.to_string() }
}

fn string_column(name: &str, repetition: Repetition) -> Type {
    Type::primitive_type_builder(name, PhysicalType::BYTE_ARRAY)
        .with_repetition(repetition)
        .with_logical_type(Some(LogicalType::String))
        .build()
        .expect("a string column")
}

fn double_column(name: &str, repetition: Repetition) -> Type {
    Type::primitive_type_builder(name, PhysicalType::DOUBLE)
        .with_repetition(repetition)
        .build()
        .expect("a double column")
}

/// The schema of a sweep with these parameter columns.
fn schema(columns: &[String]) -> Type {
    let mut fields = vec![string_column("key", Repetition::REQUIRED), string_column("scenario", Repetition::REQUIRED)];
    fields.extend(columns.iter().map(|c| double_column(c, Repetition::REQUIRED)));
    fields.push(string_column("error", Repetition::OPTIONAL));
    fields.extend(METRICS.iter().map(|m| double_column(m, Repetition::OPTIONAL)));
    fields.push(string_column("mode_sequence", Repetition::OPTIONAL));
    Type::group_type_builder("sweep")
        .with_fields(fields.into_iter().map(Arc::new).collect())
        .build()
        .expect("the sweep schema")
}

/// One column's values: required or optional strings or doubles.
enum Column {
    Strings(Vec<Option<String>>, bool),
    Doubles(Vec<Option<f64>>, bool),
}

fn columns_of(columns: &[String], rows: &[Row]) -> Vec<Column> {
    let mut out = vec![
        Column::Strings(rows.iter().map(|r| Some(r.key.clone())).collect(), true),
        Column::Strings(rows.iter().map(|r| Some(r.scenario.clone())).collect(), true),
    ];
    for (i, _) in columns.iter().enumerate() {
        out.push(Column::Doubles(rows.iter().map(|r| r.swept.get(i).map(|(_, v)| *v)).collect(), true));
    }
    out.push(Column::Strings(rows.iter().map(|r| r.error.clone()).collect(), false));
    for i in 0..METRICS.len() {
        out.push(Column::Doubles(rows.iter().map(|r| r.metrics.get(i).copied().flatten()).collect(), false));
    }
    out.push(Column::Strings(rows.iter().map(|r| r.mode_sequence.clone()).collect(), false));
    out
}

/// Writes `rows` as the table `out` (atomically: a temporary file renamed).
pub fn write(out: &Path, columns: &[String], rows: &[Row]) -> Result<(), TableError> {
    let tmp = out.with_extension("parquet.partial");
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| file_error(dir, e))?;
    }
    let file = File::create(&tmp).map_err(|e| file_error(&tmp, e))?;
    let props = Arc::new(
        WriterProperties::builder().set_created_by(format!("hev-sweep {}", env!("CARGO_PKG_VERSION"))).build(),
    );
    let mut w = SerializedFileWriter::new(file, Arc::new(schema(columns)), props).map_err(|e| file_error(&tmp, e))?;
    let mut group = w.next_row_group().map_err(|e| file_error(&tmp, e))?;
    for col in columns_of(columns, rows) {
        let mut cw = group
            .next_column()
            .map_err(|e| file_error(&tmp, e))?
            .ok_or_else(|| file_error(&tmp, "schema and columns disagree"))?;
        match col {
            Column::Strings(v, required) => {
                let values: Vec<ByteArray> = v.iter().flatten().map(|s| ByteArray::from(s.as_str())).collect();
                let def: Vec<i16> = v.iter().map(|x| i16::from(x.is_some())).collect();
                let defs = if required { None } else { Some(def.as_slice()) };
                if required && values.len() != v.len() {
                    return Err(file_error(&tmp, "a required string is missing"));
                }
                cw.typed::<ByteArrayType>().write_batch(&values, defs, None).map_err(|e| file_error(&tmp, e))?;
            }
            Column::Doubles(v, required) => {
                let values: Vec<f64> = v.iter().flatten().copied().collect();
                let def: Vec<i16> = v.iter().map(|x| i16::from(x.is_some())).collect();
                let defs = if required { None } else { Some(def.as_slice()) };
                if required && values.len() != v.len() {
                    return Err(file_error(&tmp, "a parameter value is missing"));
                }
                cw.typed::<DoubleType>().write_batch(&values, defs, None).map_err(|e| file_error(&tmp, e))?;
            }
        }
        cw.close().map_err(|e| file_error(&tmp, e))?;
    }
    group.close().map_err(|e| file_error(&tmp, e))?;
    w.close().map_err(|e| file_error(&tmp, e))?;
    std::fs::rename(&tmp, out).map_err(|e| file_error(out, e))
}

/// Writes a run's time series as Parquet: one required DOUBLE column per
/// name of `hev_plant::runs::CSV_HEADER`, one row per sample (the CSV's
/// values, the same bits). Atomically, as [`write`].
pub fn write_series<'a>(
    out: &Path,
    samples: impl Iterator<Item = &'a hev_plant::Sample> + Clone,
) -> Result<(), TableError> {
    let tmp = out.with_extension("parquet.partial");
    let names: Vec<&str> = hev_plant::runs::CSV_HEADER.split(',').collect();
    let fields = names.iter().map(|n| Arc::new(double_column(n, Repetition::REQUIRED))).collect();
    let schema = Type::group_type_builder("series").with_fields(fields).build().expect("the series schema");
    let file = File::create(&tmp).map_err(|e| file_error(&tmp, e))?;
    let props = Arc::new(
        WriterProperties::builder().set_created_by(format!("hev-sweep {}", env!("CARGO_PKG_VERSION"))).build(),
    );
    let mut w = SerializedFileWriter::new(file, Arc::new(schema), props).map_err(|e| file_error(&tmp, e))?;
    let mut group = w.next_row_group().map_err(|e| file_error(&tmp, e))?;
    for i in 0..names.len() {
        let values: Vec<f64> = samples.clone().map(|s| hev_plant::runs::csv_values(s)[i]).collect();
        let mut cw = group
            .next_column()
            .map_err(|e| file_error(&tmp, e))?
            .ok_or_else(|| file_error(&tmp, "schema and columns disagree"))?;
        cw.typed::<DoubleType>().write_batch(&values, None, None).map_err(|e| file_error(&tmp, e))?;
        cw.close().map_err(|e| file_error(&tmp, e))?;
    }
    group.close().map_err(|e| file_error(&tmp, e))?;
    w.close().map_err(|e| file_error(&tmp, e))?;
    std::fs::rename(&tmp, out).map_err(|e| file_error(out, e))
}

/// Reads a table written by [`write`] for a sweep with these parameter
/// columns (another sweep's table is refused, naming both).
pub fn read(path: &Path, columns: &[String]) -> Result<Vec<Row>, TableError> {
    let file = File::open(path).map_err(|e| file_error(path, e))?;
    let reader = SerializedFileReader::new(file).map_err(|e| file_error(path, e))?;
    let names: Vec<String> =
        reader.metadata().file_metadata().schema_descr().columns().iter().map(|c| c.name().to_string()).collect();
    let found: Vec<String> = names.iter().skip(2).take_while(|n| *n != "error").cloned().collect();
    let expected_names: Vec<String> = schema(columns).get_fields().iter().map(|f| f.name().to_string()).collect();
    if found != columns || names != expected_names {
        return Err(TableError::OtherSweep { path: path.to_path_buf(), found, expected: columns.to_vec() });
    }
    let mut rows = Vec::new();
    for rec in reader.get_row_iter(None).map_err(|e| file_error(path, e))? {
        let rec = rec.map_err(|e| file_error(path, e))?;
        let fields: Vec<&Field> = rec.get_column_iter().map(|(_, f)| f).collect();
        let string = |i: usize| match fields.get(i) {
            Some(Field::Str(s)) => Some(s.clone()),
            _ => None,
        };
        let double = |i: usize| match fields.get(i) {
            Some(Field::Double(x)) => Some(*x),
            _ => None,
        };
        let n = columns.len();
        let key = string(0).ok_or_else(|| file_error(path, "a row without a key"))?;
        rows.push(Row {
            key,
            scenario: string(1).unwrap_or_default(),
            swept: columns.iter().enumerate().map(|(i, c)| (c.clone(), double(2 + i).unwrap_or(f64::NAN))).collect(),
            error: string(2 + n),
            metrics: (0..METRICS.len()).map(|i| double(3 + n + i)).collect(),
            mode_sequence: string(3 + n + METRICS.len()),
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(key: &str, mass: f64, error: Option<&str>) -> Row {
        Row {
            key: key.into(),
            scenario: "recharge".into(),
            swept: vec![("vehicle.mass_kg".into(), mass)],
            error: error.map(str::to_string),
            metrics: (0..METRICS.len())
                .map(|i| if error.is_some() || i == 3 { None } else { Some(i as f64 + 0.5) })
                .collect(),
            mode_sequence: error.is_none().then(|| "STARTUP > CHARGING".to_string()),
        }
    }

    #[test]
    fn a_series_reads_back_as_its_csv_values() {
        let dir = std::env::temp_dir().join(format!("hev-sweep-series-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("s.parquet");
        let mut plant = hev_plant::Plant::new(hev_plant::VehicleParams::paper());
        let act = hev_plant::Actuators { throttle_pct: 30.0, ignition_on: true, ..Default::default() };
        let mut samples = Vec::new();
        for _ in 0..50 {
            plant.advance(&act, &hev_plant::Environment::default()).unwrap();
            samples.push(plant.sample());
        }
        write_series(&path, samples.iter().step_by(2)).unwrap();
        let reader = SerializedFileReader::new(File::open(&path).unwrap()).unwrap();
        let names: Vec<String> =
            reader.metadata().file_metadata().schema_descr().columns().iter().map(|c| c.name().to_string()).collect();
        assert_eq!(names.join(","), hev_plant::runs::CSV_HEADER);
        let rows: Vec<Vec<f64>> = reader
            .get_row_iter(None)
            .unwrap()
            .map(|r| {
                r.unwrap()
                    .get_column_iter()
                    .map(|(_, f)| match f {
                        Field::Double(x) => *x,
                        other => panic!("{other:?}"),
                    })
                    .collect()
            })
            .collect();
        assert_eq!(rows.len(), 25, "every other sample");
        for (row, s) in rows.iter().zip(samples.iter().step_by(2)) {
            let want = hev_plant::runs::csv_values(s);
            assert!(row.iter().zip(&want).all(|(a, b)| a.to_bits() == b.to_bits()), "{row:?} vs {want:?}");
        }
        assert!(
            rows[1][0] > rows[0][0] && rows[24][0] > 0.04,
            "the time runs: {:?}",
            rows.iter().map(|r| r[0]).collect::<Vec<_>>()
        );
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn a_table_reads_back_as_written() {
        let dir = std::env::temp_dir().join(format!("hev-sweep-table-{}", std::process::id()));
        let path = dir.join("t.parquet");
        let cols = vec!["vehicle.mass_kg".to_string()];
        let rows = vec![row("a", 1200.0, None), row("b", 1300.0, Some("vehicle.mass_kg: must be > 0"))];
        write(&path, &cols, &rows).unwrap();
        assert_eq!(read(&path, &cols).unwrap(), rows);
        assert!(!path.with_extension("parquet.partial").exists());
        let other = read(&path, &["psd.ring_to_sun_ratio".to_string()]).unwrap_err().to_string();
        assert!(other.contains("written by another sweep") && other.contains("vehicle.mass_kg"), "{other}");
        std::fs::write(&path, b"not parquet").unwrap();
        let e = read(&path, &cols).unwrap_err().to_string();
        assert!(e.starts_with(&path.display().to_string()), "{e}");
        std::fs::remove_dir_all(dir).unwrap();
    }
}
