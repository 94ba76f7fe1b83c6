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

    /// Applies `section.key=value` overrides (as `--set psd.ring_to_sun_ratio=2.5`
    /// or `--set "torque_converter.torque_ratio=[2.0, 1.5, 1.0]"`), then
    /// validates again. A value is a TOML value (a number, a boolean, a
    /// quoted string or an array; a bare word is taken as a string) of the
    /// kind the key holds; an error names the `--set` argument it came from.
    pub fn with_overrides(&self, sets: &[String], file: &Path) -> Result<Self, LoadError> {
        let err = |message: String| LoadError { file: file.to_path_buf(), message };
        let mut doc: toml::Value = toml::Value::try_from(self).map_err(|e| err(e.to_string()))?;
        for s in sets {
            let Some((key, value)) = s.split_once('=') else {
                return Err(err(format!("--set {s}: expected section.key=value")));
            };
            let value = override_value(value).map_err(|why| err(format!("--set {s}: {why}")))?;
            let slot = override_slot(&mut doc, key.trim()).map_err(|why| err(format!("--set {s}: {why}")))?;
            *slot = same_kind(slot, value).map_err(|why| err(format!("--set {s}: {}: {why}", key.trim())))?;
        }
        let text = toml::to_string(&doc).map_err(|e| err(e.to_string()))?;
        Self::from_toml_str(&text, file).map_err(|e| {
            if sets.is_empty() {
                e
            } else {
                LoadError { message: format!("with --set {}: {}", sets.join(" --set "), e.message), ..e }
            }
        })
    }
}

/// A `--set` value as TOML: `2.5`, `true`, `"text"`, `[1.0, 2.0]`; a bare
/// word (`Ecms`) is a string.
fn override_value(text: &str) -> Result<toml::Value, String> {
    let text = text.trim();
    match toml::from_str::<toml::Table>(&format!("v = {text}")) {
        Ok(mut t) => t.remove("v").ok_or_else(|| format!("{text:?} is not a value")),
        Err(_) if !text.is_empty() && text.chars().all(|c| c.is_ascii_alphanumeric() || "_-".contains(c)) => {
            Ok(toml::Value::String(text.to_string()))
        }
        Err(e) => Err(format!(
            "{text:?} is not a TOML value (a number, true or false, a \"string\" or an [array]): {}",
            e.message()
        )),
    }
}

/// The value a dotted key names in a vehicle document (it must exist).
fn override_slot<'a>(doc: &'a mut toml::Value, key: &str) -> Result<&'a mut toml::Value, String> {
    let mut node = doc;
    let mut parts = key.split('.').peekable();
    while let Some(part) = parts.next() {
        let table = node.as_table_mut().ok_or_else(|| format!("{part} is not in a section"))?;
        let last = parts.peek().is_none();
        node = table
            .get_mut(part)
            .ok_or_else(|| if last { format!("{key}: no such key") } else { format!("{key}: no section {part}") })?;
        if !last && !node.is_table() {
            return Err(format!("{key}: {part} is not a section"));
        }
    }
    Ok(node)
}

/// `new` as the kind of `old`: an integer where a float was is that float
/// (`2` for a float key means 2.0), element by element in an array; any
/// other change of kind is refused.
fn same_kind(old: &toml::Value, new: toml::Value) -> Result<toml::Value, String> {
    use toml::Value as V;
    match (old, new) {
        (V::Float(_), V::Integer(i)) => Ok(V::Float(i as f64)),
        (V::Array(o), V::Array(n)) => {
            let like = o.first();
            n.into_iter()
                .enumerate()
                .map(|(i, x)| match like {
                    Some(l) => same_kind(l, x).map_err(|why| format!("element {i}: {why}")),
                    None => Ok(x),
                })
                .collect::<Result<Vec<_>, _>>()
                .map(V::Array)
        }
        (V::Table(_), _) => Err("is a section, not a value".into()),
        (o, n) if o.type_str() == n.type_str() => Ok(n),
        (o, n) => Err(format!("expected {} like the value it replaces, not {} {n}", article(o), article(&n))),
    }
}

fn article(v: &toml::Value) -> String {
    match v.type_str() {
        t @ ("integer" | "array") => format!("an {t}"),
        t => format!("a {t}"),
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

    #[test]
    fn an_array_override_replaces_a_table_and_changes_the_vehicle() {
        let p = VehicleParams::paper();
        let n = p.torque_converter.torque_ratio.len();
        let ratio: Vec<String> = (0..n).map(|i| if i + 1 == n { "1".into() } else { "1.5".to_string() }).collect();
        let set = format!("torque_converter.torque_ratio=[{}]", ratio.join(", "));
        let q = p.with_overrides(&[set], Path::new("x")).unwrap();
        assert_ne!(q.torque_converter.torque_ratio, p.torque_converter.torque_ratio);
        assert!(q.torque_converter.torque_ratio.iter().take(n - 1).all(|r| *r == 1.5), "integers became floats");
        assert_eq!(q.torque_converter.torque_ratio[n - 1], 1.0);
    }

    #[test]
    fn a_bad_override_names_the_argument_it_came_from() {
        let p = VehicleParams::paper();
        let bad = |set: &str, needle: &str| {
            let e = p.with_overrides(&[set.to_string()], Path::new("<built-in paper.toml>")).unwrap_err().to_string();
            assert!(e.contains(&format!("--set {set}")), "{e}");
            assert!(e.contains(needle), "{e} should mention {needle}");
            assert!(!e.contains("line "), "no line of a file the user never wrote: {e}");
        };
        bad("torque_converter.torque_ratio=[1.0, 2.0", "not a TOML value");
        bad("torque_converter.torque_ratio=2.0", "expected an array");
        bad("torque_converter.torque_ratio=[1.0, \"x\"]", "element 1");
        bad("vehicle.mass_kg=[1.0]", "expected a float");
        bad("vehicle=3", "is a section");
        bad("vehicle.mass_kg.x=3", "mass_kg is not a section");
        // validation after the overrides says which --set it followed
        let e = p.with_overrides(&["vehicle.mass_kg=-3".into()], Path::new("f")).unwrap_err().to_string();
        assert!(e.contains("with --set vehicle.mass_kg=-3: vehicle.mass_kg"), "{e}");
    }
}
