//! Makes the ECU's diagnostic tables from `dbc/diagnostics.toml` (the one
//! description of its data identifiers and DTCs): the DID table
//! (`DIDS`), the dispatch of a read or a write to the field a DID names,
//! the bounds of the calibration fields, and the DTC numbers.
//!
//! What it writes cannot drift from the ECU's types: a calibration field a
//! DID names must exist with the type given (else the generated code does
//! not compile), every field of `Calibration` must have a DID (a generated
//! destructuring without `..`), and every `Dtc` variant a number (a
//! generated `match` without a wildcard).
use std::fmt::Write as _;
use std::path::Path;

const PATH: &str = "../dbc/diagnostics.toml";

fn fail(msg: &str) -> ! {
    eprintln!("ecu/build.rs: {PATH}: {msg}");
    std::process::exit(1)
}

fn str_of<'a>(t: &'a toml::Table, key: &str, what: &str) -> &'a str {
    t.get(key)
        .and_then(toml::Value::as_str)
        .unwrap_or_else(|| fail(&format!("{what}: `{key}` missing or not a string")))
}

fn opt_str<'a>(t: &'a toml::Table, key: &str) -> &'a str {
    t.get(key).and_then(toml::Value::as_str).unwrap_or("")
}

fn int_of(t: &toml::Table, key: &str, what: &str) -> i64 {
    t.get(key)
        .and_then(toml::Value::as_integer)
        .unwrap_or_else(|| fail(&format!("{what}: `{key}` missing or not an integer")))
}

fn num_of(t: &toml::Table, key: &str) -> Option<f64> {
    t.get(key).and_then(|v| v.as_float().or_else(|| v.as_integer().map(|i| i as f64)))
}

fn camel(upper_snake: &str) -> String {
    upper_snake
        .split('_')
        .map(|w| {
            let mut c = w.chars();
            c.next().map(|f| f.to_ascii_uppercase().to_string() + &c.as_str().to_ascii_lowercase()).unwrap_or_default()
        })
        .collect()
}

/// A DID's wire type: its Rust type and its length.
fn wire(ty: &str, t: &toml::Table, what: &str) -> (&'static str, i64) {
    match ty {
        "u8" => ("U8", 1),
        "u16" => ("U16", 2),
        "u32" => ("U32", 4),
        "f32" => ("F32", 4),
        "ascii" => ("Ascii", int_of(t, "len", what)),
        "bytes" => ("Bytes", int_of(t, "len", what)),
        _ => fail(&format!("{what}: type `{ty}` is none of u8, u16, u32, f32, ascii, bytes")),
    }
}

struct Did<'a> {
    id: u16,
    name: &'a str,
    ty: &'a str,
    len: i64,
    field: &'a str,
    /// The UDS server answers it (F186): in the table, not dispatched.
    server: bool,
    writable: bool,
    group: &'static str,
    min: Option<f64>,
    max: Option<f64>,
    values: Vec<&'a str>,
    unit: &'a str,
    text: &'a str,
}

fn dids<'a>(doc: &'a toml::Table, key: &str, group: &'static str) -> Vec<Did<'a>> {
    let list = doc.get(key).and_then(toml::Value::as_array).unwrap_or_else(|| fail(&format!("no `{key}` list")));
    list.iter()
        .map(|v| {
            let t = v.as_table().unwrap_or_else(|| fail(&format!("`{key}`: an entry is not a table")));
            let name = str_of(t, "name", key);
            let id = int_of(t, "id", name);
            let id = u16::try_from(id).unwrap_or_else(|_| fail(&format!("{name}: id {id:#x} is not 16 bits")));
            let ty = str_of(t, "type", name);
            let (_, len) = wire(ty, t, name);
            let access = match (group, opt_str(t, "access")) {
                ("Calibration", "") => "write",
                (_, "") => "read",
                (_, a @ ("read" | "write")) => a,
                (_, a) => fail(&format!("{name}: access `{a}` is neither read nor write")),
            };
            let values: Vec<&str> = t
                .get("values")
                .and_then(toml::Value::as_array)
                .map(|a| {
                    a.iter()
                        .map(|v| v.as_str().unwrap_or_else(|| fail(&format!("{name}: a value name is not a string"))))
                        .collect()
                })
                .unwrap_or_default();
            let (min, max) = (num_of(t, "min"), num_of(t, "max"));
            if let (Some(a), Some(b)) = (min, max)
                && a > b
            {
                fail(&format!("{name}: min {a} > max {b}"));
            }
            Did {
                id,
                name,
                ty,
                len,
                field: if t.get("server").and_then(toml::Value::as_bool) == Some(true) {
                    ""
                } else {
                    str_of(t, "field", name)
                },
                server: t.get("server").and_then(toml::Value::as_bool) == Some(true),
                writable: access == "write",
                group,
                min,
                max,
                values,
                unit: opt_str(t, "unit"),
                text: opt_str(t, "text"),
            }
        })
        .collect()
}

fn lit(x: f64) -> String {
    let s = format!("{x:?}");
    if s.contains('.') || s.contains('e') { s } else { format!("{s}.0") }
}

fn main() {
    println!("cargo:rerun-if-changed={PATH}");
    let text = std::fs::read_to_string(PATH).unwrap_or_else(|e| fail(&format!("cannot read: {e}")));
    let doc: toml::Table = toml::from_str(&text).unwrap_or_else(|e| fail(&format!("not TOML: {e}")));
    let mut all = dids(&doc, "identification", "Identification");
    all.extend(dids(&doc, "live", "Live"));
    all.extend(dids(&doc, "calibration", "Calibration"));
    let mut seen = std::collections::BTreeMap::new();
    for d in &all {
        if let Some(prev) = seen.insert(d.id, d.name) {
            fail(&format!("{} and {prev} share DID {:#06x}", d.name, d.id));
        }
        if (d.id == 0xF186) != d.server {
            fail(&format!("{}: F186 (the active session) is the server's own, and only it", d.name));
        }
    }
    let mut o = String::new();
    writeln!(o, "// Generated by ecu/build.rs from dbc/diagnostics.toml. Do not edit.").unwrap();

    // the table
    writeln!(o, "/// Every data identifier of `dbc/diagnostics.toml`, in its order.").unwrap();
    writeln!(o, "pub static DIDS: &[DidSpec] = &[").unwrap();
    for d in &all {
        let kind = match d.ty {
            "u8" => "DidType::U8".to_string(),
            "u16" => "DidType::U16".to_string(),
            "u32" => "DidType::U32".to_string(),
            "f32" => "DidType::F32".to_string(),
            "ascii" => "DidType::Ascii".to_string(),
            _ => "DidType::Bytes".to_string(),
        };
        let values: Vec<String> = d.values.iter().map(|v| format!("{v:?}")).collect();
        writeln!(
            o,
            "    DidSpec {{ id: {:#06x}, name: {:?}, ty: {kind}, len: {}, group: DidGroup::{}, writable: {}, unit: {:?}, min: {}, max: {}, values: &[{}], text: if cfg!(feature = \"texts\") {{ {:?} }} else {{ \"\" }} }},",
            d.id,
            d.name,
            d.len,
            d.group,
            d.writable,
            d.unit,
            d.min.map_or("None".into(), |m| format!("Some({})", lit(m))),
            d.max.map_or("None".into(), |m| format!("Some({})", lit(m))),
            values.join(", "),
            d.text,
        )
        .unwrap();
    }
    writeln!(o, "];\n").unwrap();

    // the identifiers as constants
    writeln!(o, "/// The data identifiers by name.\npub mod did {{").unwrap();
    for d in &all {
        let mut c = String::new();
        for (i, ch) in d.name.chars().enumerate() {
            if ch.is_ascii_uppercase() && i > 0 {
                c.push('_');
            }
            c.push(ch.to_ascii_uppercase());
        }
        writeln!(o, "    /// {:#06x}: {}\n    pub const {c}: u16 = {:#06x};", d.id, d.text.replace('\n', " "), d.id)
            .unwrap();
    }
    writeln!(o, "}}\n").unwrap();

    // what the ECU answers for the identification and live DIDs
    writeln!(o, "/// The values behind the identification and live DIDs, one method each\n/// (the ECU implements it: a DID added to the file is a method to write).").unwrap();
    writeln!(o, "pub trait DidSource {{").unwrap();
    writeln!(o, "    /// The calibration the calibration DIDs read.\n    fn calibration(&self) -> &Calibration;")
        .unwrap();
    writeln!(
        o,
        "    /// The calibration the calibration DIDs write.\n    fn calibration_mut(&mut self) -> &mut Calibration;"
    )
    .unwrap();
    for d in all.iter().filter(|d| d.group != "Calibration" && !d.server) {
        match d.ty {
            "ascii" | "bytes" => writeln!(
                o,
                "    /// {}: {} ({} bytes; an ascii value shorter is padded with spaces)\n    fn {}(&self, out: &mut Response) -> Result<(), Nrc>;",
                d.name, d.text, d.len, d.field
            )
            .unwrap(),
            t => writeln!(o, "    /// {}: {}\n    fn {}(&self) -> {t};", d.name, d.text, d.field).unwrap(),
        }
        if d.writable {
            writeln!(
                o,
                "    /// Writes {} ({} bytes, checked by the caller's length check).\n    fn set_{}(&mut self, data: &[u8]) -> Result<(), Nrc>;",
                d.name, d.len, d.field
            )
            .unwrap();
        }
    }
    writeln!(o, "}}\n").unwrap();

    // read dispatch
    writeln!(
        o,
        "/// Appends the value of `did` (`None`: not one of the file's).\npub fn read(did: u16, src: &impl DidSource, out: &mut Response) -> Option<Result<(), Nrc>> {{\n    let cal = src.calibration();\n    Some(match did {{"
    )
    .unwrap();
    for d in all.iter().filter(|d| !d.server) {
        let expr = if d.group == "Calibration" {
            let f = format!("cal.{}", d.field);
            match (d.ty, d.values.is_empty()) {
                ("u8", false) => format!("put(out, &[{f} as u8])"),
                ("f32", _) | ("u8", _) | ("u16", _) | ("u32", _) => format!("put(out, &{f}.to_be_bytes())"),
                _ => fail(&format!("{}: a calibration field is u8, u16, u32 or f32", d.name)),
            }
        } else {
            match d.ty {
                "ascii" => format!("fixed(out, {}, |o| src.{}(o), PAD_ASCII)", d.len, d.field),
                "bytes" => format!("fixed(out, {}, |o| src.{}(o), 0)", d.len, d.field),
                _ => format!("put(out, &src.{}().to_be_bytes())", d.field),
            }
        };
        writeln!(o, "        {:#06x} => {expr},", d.id).unwrap();
    }
    writeln!(o, "        _ => return None,\n    }})\n}}\n").unwrap();

    // the same values of the number DIDs, into 4 bytes on the stack (XCP's
    // reads, which must not take a response buffer's kilobyte)
    writeln!(
        o,
        "/// The value of a number DID (u8, u16, u32, f32), big-endian, and its\n/// length (`None`: not a number DID of the file's).\npub fn read_number(did: u16, src: &impl DidSource) -> Option<([u8; 4], usize)> {{\n    let cal = src.calibration();\n    Some(match did {{"
    )
    .unwrap();
    for d in all.iter().filter(|d| !d.server && matches!(d.ty, "u8" | "u16" | "u32" | "f32")) {
        let value = if d.group == "Calibration" {
            let f = format!("cal.{}", d.field);
            if d.ty == "u8" && !d.values.is_empty() { format!("[{f} as u8]") } else { format!("{f}.to_be_bytes()") }
        } else {
            format!("src.{}().to_be_bytes()", d.field)
        };
        writeln!(o, "        {:#06x} => number({value}),", d.id).unwrap();
    }
    writeln!(o, "        _ => return None,\n    }})\n}}\n").unwrap();

    // write dispatch
    writeln!(
        o,
        "/// Writes `did` from `data` (`None`: not one of the file's writable\n/// DIDs). A calibration value is bounded by the file's min and max, then\n/// the whole record by `Calibration::is_plausible`; refused, the old\n/// calibration is kept.\npub fn write(did: u16, data: &[u8], src: &mut impl DidSource) -> Option<Result<(), Nrc>> {{\n    Some(match did {{"
    )
    .unwrap();
    for d in all.iter().filter(|d| d.writable) {
        let body = if d.group == "Calibration" {
            let f = format!("c.{}", d.field);
            let parse = match (d.ty, d.values.is_empty()) {
                ("u8", false) => {
                    let arms: String = d
                        .values
                        .iter()
                        .enumerate()
                        .map(|(i, v)| {
                            format!("Some({i}) => Some(crate::calibration::{}::{}), ", d.field_type_hint(), camel(v))
                        })
                        .collect();
                    format!("match be::<1>(data).map(|[b]| b) {{ {arms}_ => None }}")
                }
                ("u8", true) => bounded("u8", 1, d),
                ("u16", _) => bounded("u16", 2, d),
                ("u32", _) => bounded("u32", 4, d),
                ("f32", _) => bounded("f32", 4, d),
                _ => fail(&format!("{}: a calibration field is u8, u16, u32 or f32", d.name)),
            };
            format!("calibrated(src.calibration_mut(), data.len() == {}, {parse}, |c, v| {f} = v)", d.len)
        } else {
            format!(
                "if data.len() == {} {{ src.set_{}(data) }} else {{ Err(Nrc::IncorrectMessageLengthOrInvalidFormat) }}",
                d.len, d.field
            )
        };
        writeln!(o, "        {:#06x} => {body},", d.id).unwrap();
    }
    writeln!(o, "        _ => return None,\n    }})\n}}\n").unwrap();

    // every calibration field has a DID
    let cal: Vec<&Did> = all.iter().filter(|d| d.group == "Calibration").collect();
    let top: Vec<String> = cal.iter().filter(|d| !d.field.contains('.')).map(|d| format!("{}: _", d.field)).collect();
    let mut nested: std::collections::BTreeMap<&str, Vec<&str>> = Default::default();
    for d in &cal {
        if let Some((group, f)) = d.field.split_once('.') {
            nested.entry(group).or_default().push(f);
        }
    }
    let mut pats = top.clone();
    for (group, fields) in &nested {
        let ty = match *group {
            "ecms" => "crate::calibration::EcmsParams",
            g => fail(&format!("calibration group `{g}` is not known to ecu/build.rs")),
        };
        pats.push(format!(
            "{group}: {ty} {{ {} }}",
            fields.iter().map(|f| format!("{f}: _")).collect::<Vec<_>>().join(", ")
        ));
    }
    writeln!(
        o,
        "/// Does not compile unless every field of `Calibration` has a DID.\n#[allow(dead_code)]\nfn every_calibration_field_has_a_did(c: &Calibration) {{\n    let Calibration {{ {} }} = *c;\n}}\n",
        pats.join(", ")
    )
    .unwrap();

    // DTCs
    let list = doc.get("dtc").and_then(toml::Value::as_array).unwrap_or_else(|| fail("no `dtc` list"));
    writeln!(o, "/// Every DTC of `dbc/diagnostics.toml`.\npub static DTCS: &[DtcSpec] = &[").unwrap();
    let mut arms = String::new();
    let mut codes = std::collections::BTreeSet::new();
    for v in list {
        let t = v.as_table().unwrap_or_else(|| fail("`dtc`: an entry is not a table"));
        let variant = str_of(t, "variant", "dtc");
        let code = str_of(t, "code", variant);
        let ftb = int_of(t, "ftb", variant);
        let number = j2012(code, variant) << 8 | (ftb as u32 & 0xFF);
        if !codes.insert(number) {
            fail(&format!("{variant}: {code}-{ftb:02X} is another DTC's"));
        }
        let text = opt_str(t, "text");
        writeln!(o, "    DtcSpec {{ dtc: Dtc::{variant}, code: {code:?}, number: {number:#08x}, text: if cfg!(feature = \"texts\") {{ {text:?} }} else {{ \"\" }} }},")
            .unwrap();
        writeln!(arms, "        Dtc::{variant} => {number:#08x},").unwrap();
    }
    writeln!(o, "];\n").unwrap();
    writeln!(o, "/// A DTC's three bytes (SAE J2012 code, failure type byte).\npub const fn dtc_number(d: Dtc) -> u32 {{\n    match d {{\n{arms}    }}\n}}").unwrap();

    let out = Path::new(&std::env::var("OUT_DIR").unwrap_or_else(|_| fail("OUT_DIR unset"))).join("diag_tables.rs");
    std::fs::write(&out, o).unwrap_or_else(|e| fail(&format!("cannot write {}: {e}", out.display())));
}

trait FieldType {
    fn field_type_hint(&self) -> &'static str;
}

impl FieldType for Did<'_> {
    /// The Rust enum behind a calibration field with named values.
    fn field_type_hint(&self) -> &'static str {
        match self.field {
            "strategy" => "Strategy",
            f => fail(&format!("{}: no enum is known for the calibration field `{f}`", self.name)),
        }
    }
}

/// A bounded parse of a calibration value: `Some(v)` within the file's min and max.
fn bounded(ty: &str, n: usize, d: &Did) -> String {
    let conv = |x: f64| if ty == "f32" { lit(x) } else { format!("{}", x as i64) };
    // an unsigned value is never below 0: no comparison to warn of
    let lo = d.min.filter(|m| ty == "f32" || *m > 0.0).map(conv);
    let cond = match (lo, d.max.map(conv)) {
        (Some(a), Some(b)) => format!("({a}..={b}).contains(&v)"),
        (Some(a), None) => format!("v >= {a}"),
        (None, Some(b)) => format!("v <= {b}"),
        (None, None) => "true".to_string(),
    };
    format!("be::<{n}>(data).map({ty}::from_be_bytes).filter(|&v| {cond})")
}

/// SAE J2012's five-character code as its two bytes: the letter (P, C, B,
/// U) in the top two bits, then the four hex digits' 14 bits.
fn j2012(code: &str, what: &str) -> u32 {
    let b = code.as_bytes();
    if b.len() != 5 {
        fail(&format!("{what}: `{code}` is not a J2012 code like P0219"));
    }
    let letter = match b[0] {
        b'P' => 0,
        b'C' => 1,
        b'B' => 2,
        b'U' => 3,
        _ => fail(&format!("{what}: `{code}` does not start with P, C, B or U")),
    };
    let digits =
        u32::from_str_radix(&code[1..], 16).unwrap_or_else(|_| fail(&format!("{what}: `{code}`: not hex digits")));
    if digits > 0x3FFF {
        fail(&format!("{what}: `{code}`: the first digit is 0-3"));
    }
    letter << 14 | digits
}
