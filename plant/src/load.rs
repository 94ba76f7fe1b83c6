//! Vehicle files: TOML with unit-suffixed keys, validated on load.
use std::fmt;
use std::path::{Path, PathBuf};

use crate::params::{ParamError, VehicleParams};

/// The default vehicle (the paper's), built into the binary.
pub const PAPER_TOML: &str = include_str!("../vehicles/paper.toml");

/// A vehicle file that cannot be used: the file, and what is wrong.
#[derive(Debug)]
pub struct LoadError {
    /// The file (or `<built-in paper.toml>`).
    pub file: PathBuf,
    /// What is wrong, naming the key.
    pub message: String,
}

impl fmt::Display for LoadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.file.display(), self.message)
    }
}

impl std::error::Error for LoadError {}

impl From<(PathBuf, ParamError)> for LoadError {
    fn from((file, e): (PathBuf, ParamError)) -> Self {
        LoadError { file, message: e.to_string() }
    }
}

/// Keys that earlier vehicle files had, and why they went: a file that
/// still sets one is refused (as any unknown key is), with the reason.
const RETIRED: [(&str, &str); 2] = [
    (
        "engine_slope_step_rad_s",
        "the engine's slope in the step's Jacobian is now the map's own (its cell's slope, the governor's gain, \
         the limiter's ramp), not a central difference over this step: remove the key",
    ),
    (
        "converter_slope_step_rad_s",
        "the converter's Jacobian is now its curves' own (their segment slopes), not a forward difference over \
         this step: remove the key",
    ),
];

/// A parse error, with the reason first if it is a retired key's.
fn retired(message: String) -> String {
    match RETIRED.iter().find(|(key, _)| message.contains(&format!("unknown field `{key}`"))) {
        Some((key, why)) => format!("solver.{key} is retired: {why}\n{message}"),
        None => message,
    }
}

impl VehicleParams {
    /// Parses and validates TOML text; `file` names it in errors.
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Self, LoadError> {
        let p: VehicleParams = toml::from_str(text)
            .map_err(|e| LoadError { file: file.to_path_buf(), message: retired(e.to_string()) })?;
        p.validate().map_err(|e| LoadError::from((file.to_path_buf(), e)))?;
        Ok(p)
    }

    /// Reads, parses and validates a vehicle file.
    pub fn from_toml_file(path: &Path) -> Result<Self, LoadError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| LoadError { file: path.to_path_buf(), message: format!("cannot read: {e}") })?;
        Self::from_toml_str(&text, path)
    }

    /// The paper's vehicle (Appendix A and the documented choices).
    pub fn paper() -> Self {
        match Self::from_toml_str(PAPER_TOML, Path::new("<built-in paper.toml>")) {
            Ok(p) => p,
            // The built-in file is checked by a unit test; reaching this is a build defect.
            Err(e) => panic!("built-in vehicle is invalid: {e}"),
        }
    }

    /// Applies `section.key=value` overrides (as `--set psd.ring_to_sun_ratio=2.5`),
    /// then validates again.
    pub fn with_overrides(&self, sets: &[String], file: &Path) -> Result<Self, LoadError> {
        let mut doc: toml::Value =
            toml::Value::try_from(self).map_err(|e| LoadError { file: file.to_path_buf(), message: e.to_string() })?;
        for s in sets {
            let Some((key, value)) = s.split_once('=') else {
                return Err(LoadError {
                    file: file.to_path_buf(),
                    message: format!("--set {s}: expected section.key=value"),
                });
            };
            let value: toml::Value = match value.trim().parse::<f64>() {
                Ok(x) if value.contains('.') || value.contains('e') => toml::Value::Float(x),
                Ok(x) => {
                    if let Ok(i) = value.trim().parse::<i64>() {
                        toml::Value::Integer(i)
                    } else {
                        toml::Value::Float(x)
                    }
                }
                Err(_) => toml::Value::String(value.trim().to_string()),
            };
            let mut node = &mut doc;
            let parts: Vec<&str> = key.trim().split('.').collect();
            for (i, part) in parts.iter().enumerate() {
                let table = node.as_table_mut().ok_or_else(|| LoadError {
                    file: file.to_path_buf(),
                    message: format!("--set {key}: {part} is not a section"),
                })?;
                if i + 1 == parts.len() {
                    let old = table.get(*part).ok_or_else(|| LoadError {
                        file: file.to_path_buf(),
                        message: format!("--set {key}: no such key"),
                    })?;
                    // Keep floats floats: 2 for a float key means 2.0.
                    let value = match (old, value.clone()) {
                        (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                        (_, v) => v,
                    };
                    table.insert(part.to_string(), value);
                    break;
                }
                node = table.get_mut(*part).ok_or_else(|| LoadError {
                    file: file.to_path_buf(),
                    message: format!("--set {key}: no section {part}"),
                })?;
            }
        }
        let text = toml::to_string(&doc).map_err(|e| LoadError { file: file.to_path_buf(), message: e.to_string() })?;
        Self::from_toml_str(&text, file)
    }
}

/// The vehicle a command line asks for: a file, or the built-in paper
/// vehicle, with `section.key=value` overrides applied and validated.
pub fn load_vehicle(path: Option<&Path>, sets: &[String]) -> Result<VehicleParams, LoadError> {
    let (base, file) = match path {
        Some(p) => (VehicleParams::from_toml_file(p)?, p.to_path_buf()),
        None => (VehicleParams::paper(), PathBuf::from("<built-in paper.toml>")),
    };
    base.with_overrides(sets, &file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_in_vehicle_is_valid() {
        let p = VehicleParams::paper();
        assert_eq!(p.vehicle.mass_kg, 1200.0);
        assert_eq!(p.psd.ring_to_sun_ratio, 2.0);
    }

    fn fails_with(text: &str, needle: &str) {
        let err = VehicleParams::from_toml_str(text, Path::new("bad.toml")).unwrap_err().to_string();
        assert!(err.starts_with("bad.toml: "), "{err}");
        assert!(err.contains(needle), "{err} should mention {needle}");
    }

    #[test]
    fn missing_key_is_named() {
        fails_with(&PAPER_TOML.replace("mass_kg = 1200.0", ""), "mass_kg");
    }

    #[test]
    fn negative_mass_is_refused() {
        fails_with(
            &PAPER_TOML.replace("mass_kg = 1200.0", "mass_kg = -1200.0"),
            "vehicle.mass_kg: must be greater than 0",
        );
    }

    #[test]
    fn numerical_shapes_validate_themselves_and_default_when_left_out() {
        fails_with(
            &PAPER_TOML.replace("friction_sharpness = 4.0", "friction_sharpness = 0.0"),
            "solver.friction_sharpness: must be greater than 0",
        );
        fails_with(
            &PAPER_TOML.replace("rolling_ramp_rad_s = 0.5", "rolling_ramp_rad_s = -1.0"),
            "solver.rolling_ramp_rad_s",
        );
        let keys = ["friction_sharpness", "rolling_ramp_rad_s", "stopped_engine_damping_nm_s_per_rad"];
        let bare: String =
            PAPER_TOML.lines().filter(|l| !keys.iter().any(|k| l.starts_with(k))).collect::<Vec<_>>().join("\n");
        let p = VehicleParams::from_toml_str(&bare, Path::new("bare.toml")).unwrap();
        assert_eq!(p.solver, VehicleParams::paper().solver, "the file's values are the defaults");
    }

    #[test]
    fn a_retired_key_is_refused_with_its_reason() {
        for (key, why) in
            [("engine_slope_step_rad_s", "engine's slope"), ("converter_slope_step_rad_s", "converter's Jacobian")]
        {
            let text =
                PAPER_TOML.replace("friction_sharpness = 4.0", &format!("{key} = 0.5\nfriction_sharpness = 4.0"));
            let e = VehicleParams::from_toml_str(&text, Path::new("old.toml")).unwrap_err().to_string();
            assert!(e.starts_with(&format!("old.toml: solver.{key} is retired: ")), "{e}");
            assert!(e.contains(why) && e.contains("remove the key") && e.contains("line"), "{e}");
        }
        // any other unknown key: the parser's message alone
        let e = VehicleParams::from_toml_str(
            &PAPER_TOML.replace("friction_sharpness = 4.0", "x_rad_s = 1.0\nfriction_sharpness = 4.0"),
            Path::new("f.toml"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("x_rad_s") && !e.contains("retired"), "{e}");
    }

    #[test]
    fn nan_is_refused() {
        fails_with(
            &PAPER_TOML.replace("drag_coefficient = 0.4", "drag_coefficient = nan"),
            "vehicle.drag_coefficient: not a finite",
        );
    }

    #[test]
    fn non_monotonic_table_is_refused() {
        fails_with(
            &PAPER_TOML.replace("speed_ratio = [-1.0, 0.0, 0.3,", "speed_ratio = [-1.0, 0.3, 0.0,"),
            "torque_converter.speed_ratio: breakpoint 2 is not greater",
        );
    }

    #[test]
    fn unknown_key_is_refused() {
        fails_with(&PAPER_TOML.replace("mass_kg = 1200.0", "mass_kg = 1200.0\nmass_lb = 3"), "mass_lb");
    }

    #[test]
    fn overrides_apply_and_validate() {
        let p = VehicleParams::paper();
        let q = p.with_overrides(&["psd.ring_to_sun_ratio=2.5".into()], Path::new("x")).unwrap();
        assert_eq!(q.psd.ring_to_sun_ratio, 2.5);
        let e = p.with_overrides(&["vehicle.mass_kg=-3".into()], Path::new("x")).unwrap_err();
        assert!(e.to_string().contains("vehicle.mass_kg"), "{e}");
        assert!(p.with_overrides(&["psd.nope=1".into()], Path::new("x")).is_err());
    }
}
