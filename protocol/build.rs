//! Generates the message types of `dbc/hev.dbc` at build time.
//!
//! The DBC is the only place a frame is defined. This script reads it with
//! `can-dbc` and writes `$OUT_DIR/messages.rs`:
//! - one `static` [`SignalSpec`]/[`MessageSpec`] table per message (layout,
//!   scaling, range, unit, value table, comment, cycle time, E2E data ID);
//! - one struct per message over its `[u8; 8]` payload, with a typed getter,
//!   a range-checked (strict) setter and a saturating setter per signal, and
//!   each scaled signal's range as `*_MIN`/`*_MAX` constants, named after the
//!   signal with its unit as suffix (`EngineSpeed` in rpm → `engine_speed_rpm()`);
//! - one enum per value table, keeping unknown raw values as `Unknown(raw)`;
//! - the `Message` enum over all of them;
//! - each message's receivers, for the nodes' acceptance filters.
//!
//! One function per generated item: [`message_spec`], [`value_table_enum`],
//! [`message_struct`] with [`accessor`], [`message_enum`].
//!
//! All bit packing goes through the one generic codec in `src/signal.rs`; the
//! generated code only passes it the table entries.
use std::{collections::BTreeMap, env, fmt::Write as _, fs, path::PathBuf};

use can_dbc::{AttributeValue, ByteOrder, Dbc, MessageId, MultiplexIndicator, NumericValue, ValueType};

const DBC_PATH: &str = "../dbc/hev.dbc";

fn main() {
    println!("cargo:rerun-if-changed={DBC_PATH}");
    println!("cargo:rerun-if-changed=build.rs");
    let text = fs::read_to_string(DBC_PATH).unwrap_or_else(|e| fail(&format!("cannot read {DBC_PATH}: {e}")));
    let dbc = Dbc::try_from(text.as_str()).unwrap_or_else(|e| fail(&format!("{DBC_PATH} does not parse: {e:?}")));
    let code = generate(&dbc);
    let out = PathBuf::from(env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    fs::write(out.join("messages.rs"), code).expect("write messages.rs");
}

fn fail(msg: &str) -> ! {
    panic!("hev-protocol build: {msg}");
}

fn num(v: &NumericValue) -> f64 {
    match *v {
        NumericValue::Uint(u) => u as f64,
        NumericValue::Int(i) => i as f64,
        NumericValue::Double(d) => d,
    }
}

fn attr_int(dbc: &Dbc, id: MessageId, name: &str) -> Option<i64> {
    match dbc.resolved_message_attribute(id, name)? {
        AttributeValue::Uint(u) => Some(*u as i64),
        AttributeValue::Int(i) => Some(*i),
        AttributeValue::Double(d) => Some(*d as i64),
        AttributeValue::String(_) => None,
    }
}

/// `EngineSpeed` → `engine_speed`; `PLANT_Engine_Crc` → `plant_engine_crc`.
fn snake(name: &str) -> String {
    let mut out = String::new();
    let chars: Vec<char> = name.chars().collect();
    for (i, &c) in chars.iter().enumerate() {
        if c == '_' {
            if !out.ends_with('_') {
                out.push('_');
            }
            continue;
        }
        if c.is_ascii_uppercase() {
            let prev_lower = i > 0 && (chars[i - 1].is_ascii_lowercase() || chars[i - 1].is_ascii_digit());
            let next_lower = i + 1 < chars.len() && chars[i + 1].is_ascii_lowercase();
            let prev_upper = i > 0 && chars[i - 1].is_ascii_uppercase();
            if !out.is_empty() && !out.ends_with('_') && (prev_lower || (prev_upper && next_lower)) {
                out.push('_');
            }
            out.push(c.to_ascii_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}

/// `PLANT_Engine` → `PlantEngine`; `ICE_ONLY` → `IceOnly`.
fn camel(name: &str) -> String {
    snake(name)
        .split('_')
        .filter(|s| !s.is_empty())
        .map(|s| {
            let mut c = s.chars();
            match c.next() {
                Some(f) => f.to_ascii_uppercase().to_string() + c.as_str(),
                None => String::new(),
            }
        })
        .collect()
}

/// The suffix a unit gives an accessor's name, so values carry their unit.
fn unit_suffix(unit: &str, msg: &str, sig: &str) -> &'static str {
    match unit {
        "" => "",
        "%" => "_pct",
        "rpm" => "_rpm",
        "N" => "_n",
        "Nm" => "_nm",
        "V" => "_v",
        "A" => "_a",
        "km/h" => "_kph",
        "m/s" => "_mps",
        "g/s" => "_g_per_s",
        "g" => "_g",
        "m" => "_m",
        "s" => "_s",
        "ms" => "_ms",
        other => fail(&format!("{msg}.{sig}: unit {other:?} has no accessor suffix; add it to unit_suffix()")),
    }
}

fn lit(x: f64) -> String {
    let s = format!("{x:?}");
    if s.contains('.') || s.contains('e') || s.contains("inf") || s.contains("NaN") { s } else { format!("{s}.0") }
}

fn esc(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"")
}

enum Kind {
    /// A value table: an enum with `Unknown(raw)`.
    Enum { type_name: String },
    /// One bit without a value table.
    Bool,
    /// Factor 1, offset 0: the raw integer.
    Int { ty: &'static str },
    /// Scaled: a float (`f64` past 24 bits, where `f32` would lose counts).
    Float { ty: &'static str },
}

/// What a message's generated items need to know of it.
struct MsgInfo<'a> {
    msg: &'a can_dbc::Message,
    raw_id: u16,
    /// Struct name, `PLANT_Engine` → `PlantEngine`.
    ty: String,
    /// Its table's name, `PLANT_ENGINE_SPEC`.
    spec_name: String,
    cycle: i64,
    send_type: i64,
    transmitter: String,
    /// The DBC's receivers of any of its signals, as a Rust slice body.
    receivers: String,
    comment: &'a str,
    /// The `E2eConfig` expression, or `None`.
    e2e: String,
    crc_idx: Option<usize>,
    counter_idx: Option<usize>,
}

/// What one signal's generated items need to know of it.
struct SigInfo<'a> {
    s: &'a can_dbc::Signal,
    signed: bool,
    min: f64,
    max: f64,
    choices: &'a [can_dbc::ValDescription],
    comment: &'a str,
    /// Accessor name, with the unit as suffix.
    fname: String,
    /// `SIGNALS[idx]`: the signal's table entry as a constant, so that an
    /// accessor's layout and scaling fold into its code (the checked
    /// setters, whose errors name the signal).
    spec_ref: String,
    /// `CODECS[idx]`: its layout and scaling alone (the getters and the
    /// unchecked and saturating setters; an image that uses only these does
    /// not link the names and value tables).
    codec_ref: String,
    kind: Kind,
}

/// Every item of `messages.rs`: per message its table, value-table enums
/// and struct; then the `Message` enum and the `MESSAGES` list.
fn generate(dbc: &Dbc) -> String {
    let mut o = String::new();
    let mut all_specs = Vec::new();
    let mut variants = Vec::new();
    let mut seen_ids = BTreeMap::new();
    writeln!(o, "// Generated by protocol/build.rs from dbc/hev.dbc. Do not edit.").unwrap();
    for msg in &dbc.messages {
        let m = msg_info(dbc, msg);
        if let Some(prev) = seen_ids.insert(m.raw_id, msg.name.clone()) {
            fail(&format!("{} and {prev} share ID {:#x}", msg.name, m.raw_id));
        }
        let mut sig_specs = String::new();
        let mut accessors = String::new();
        let mut enums = String::new();
        for (idx, s) in msg.signals.iter().enumerate() {
            let si = sig_info(dbc, &m, idx, s);
            writeln!(sig_specs, "{}", signal_spec(&m, &si)).unwrap();
            if let Kind::Enum { type_name } = &si.kind {
                writeln!(enums, "{}", value_table_enum(&m, &si, type_name)).unwrap();
            }
            write!(accessors, "{}", accessor(&si)).unwrap();
        }
        writeln!(o, "{}", message_spec(&m, &sig_specs)).unwrap();
        write!(o, "{enums}{}", message_struct(&m, &accessors)).unwrap();
        all_specs.push(m.spec_name);
        variants.push(m.ty);
    }
    write!(o, "{}", message_enum(&variants, &all_specs)).unwrap();
    o
}

/// A message's facts, checked: 11-bit ID, 8 bytes, E2E layout.
fn msg_info<'a>(dbc: &'a Dbc, msg: &'a can_dbc::Message) -> MsgInfo<'a> {
    let MessageId::Standard(raw_id) = msg.id else {
        fail(&format!("{}: extended IDs are not used on this bus", msg.name));
    };
    if msg.size != 8 {
        fail(&format!("{}: every frame is 8 bytes (classic CAN); it has {}", msg.name, msg.size));
    }
    let cycle = attr_int(dbc, msg.id, "GenMsgCycleTime").unwrap_or(0);
    let mut rx_nodes: Vec<&str> = msg
        .signals
        .iter()
        .flat_map(|s| s.receivers.iter().map(String::as_str))
        .filter(|r| *r != "Vector__XXX")
        .collect();
    rx_nodes.sort_unstable();
    rx_nodes.dedup();
    let (e2e, crc_idx, counter_idx) = e2e_config(dbc, msg, cycle);
    MsgInfo {
        msg,
        raw_id,
        ty: camel(&msg.name),
        spec_name: format!("{}_SPEC", snake(&msg.name).to_uppercase()),
        cycle,
        send_type: attr_int(dbc, msg.id, "GenMsgSendType").unwrap_or(0),
        transmitter: msg.transmitter.clone().unwrap_or_default(),
        receivers: rx_nodes.iter().map(|r| format!("\"{r}\"")).collect::<Vec<_>>().join(", "),
        comment: dbc.message_comment(msg.id).unwrap_or(""),
        e2e,
        crc_idx,
        counter_idx,
    }
}

/// The message's E2E Profile 11 configuration: CRC in byte 0, counter in
/// the low nibble of byte 1, and an `E2EDataId`, all or none.
fn e2e_config(dbc: &Dbc, msg: &can_dbc::Message, cycle: i64) -> (String, Option<usize>, Option<usize>) {
    let data_id = attr_int(dbc, msg.id, "E2EDataId").unwrap_or(0);
    let timeout_cycles = attr_int(dbc, msg.id, "E2ETimeoutCycles").unwrap_or(3);
    let crc_name = format!("{}_Crc", msg.name);
    let counter_name = format!("{}_Counter", msg.name);
    let crc_idx = msg.signals.iter().position(|s| s.name == crc_name);
    let counter_idx = msg.signals.iter().position(|s| s.name == counter_name);
    let e2e = match (crc_idx, counter_idx, data_id) {
        (Some(c), Some(n), id) if id > 0 => {
            let (cs, ns) = (&msg.signals[c], &msg.signals[n]);
            if cs.start_bit != 0 || cs.size != 8 || ns.start_bit != 8 || ns.size != 4 {
                fail(&format!(
                    "{}: E2E Profile 11 wants the CRC in byte 0 and the counter in the low nibble of byte 1",
                    msg.name
                ));
            }
            format!(
                "Some(crate::e2e::E2eConfig {{ data_id: {id}, cycle_time_ms: {cycle}, timeout_cycles: {timeout_cycles} }})"
            )
        }
        (None, None, 0) => "None".to_string(),
        _ => fail(&format!("{}: E2E needs {crc_name}, {counter_name} and an E2EDataId together", msg.name)),
    };
    (e2e, crc_idx, counter_idx)
}

/// A signal's facts, checked: plain, Intel, within 8 bytes, min ≤ max.
fn sig_info<'a>(dbc: &'a Dbc, m: &MsgInfo<'a>, idx: usize, s: &'a can_dbc::Signal) -> SigInfo<'a> {
    let msg = m.msg;
    if s.multiplexer_indicator != MultiplexIndicator::Plain {
        fail(&format!("{}.{}: multiplexing is not supported", msg.name, s.name));
    }
    if s.byte_order != ByteOrder::LittleEndian {
        fail(&format!("{}.{}: only Intel (little-endian, @1) signals are supported", msg.name, s.name));
    }
    if s.size == 0 || s.start_bit + s.size > 64 {
        fail(&format!("{}.{}: bits {}..{} do not fit 8 bytes", msg.name, s.name, s.start_bit, s.start_bit + s.size));
    }
    let signed = s.value_type == ValueType::Signed;
    let choices = dbc.value_descriptions_for_signal(msg.id, &s.name).unwrap_or(&[]);
    let (min, max) = (num(&s.min), num(&s.max));
    if min > max {
        fail(&format!("{}.{}: min {min} > max {max}", msg.name, s.name));
    }
    let base = if Some(idx) == m.crc_idx {
        "e2e_crc".to_string()
    } else if Some(idx) == m.counter_idx {
        "e2e_counter".to_string()
    } else {
        snake(&s.name)
    };
    SigInfo {
        s,
        signed,
        min,
        max,
        choices,
        comment: dbc.signal_comment(msg.id, &s.name).unwrap_or(""),
        fname: format!("{base}{}", unit_suffix(&s.unit, &msg.name, &s.name)),
        spec_ref: format!("{}[{idx}]", signals_name(m)),
        codec_ref: format!("{}[{idx}]", codecs_name(m)),
        kind: signal_kind(m, s, signed, choices),
    }
}

/// What Rust type a signal reads as.
fn signal_kind(m: &MsgInfo, s: &can_dbc::Signal, signed: bool, choices: &[can_dbc::ValDescription]) -> Kind {
    let integral = s.factor == 1.0 && s.offset == 0.0;
    if !choices.is_empty() {
        if !integral {
            fail(&format!("{}.{}: a value table wants factor 1, offset 0", m.msg.name, s.name));
        }
        Kind::Enum { type_name: format!("{}{}", m.ty, camel(&s.name)) }
    } else if s.size == 1 && !signed && integral {
        Kind::Bool
    } else if integral {
        let ty = match (signed, s.size) {
            (false, 0..=8) => "u8",
            (false, 9..=16) => "u16",
            (false, 17..=32) => "u32",
            (false, _) => "u64",
            (true, 0..=8) => "i8",
            (true, 9..=16) => "i16",
            (true, 17..=32) => "i32",
            (true, _) => "i64",
        };
        Kind::Int { ty }
    } else {
        Kind::Float { ty: if s.size > 24 { "f64" } else { "f32" } }
    }
}

/// The signal's `SignalSpec` table entry.
fn signal_spec(m: &MsgInfo, si: &SigInfo) -> String {
    let s = si.s;
    let choice_lits: Vec<String> =
        si.choices.iter().map(|c| format!("({}, \"{}\")", c.id, esc(&c.description))).collect();
    format!(
        "    SignalSpec {{ message: \"{}\", name: \"{}\", start_bit: {}, size: {}, signed: {}, factor: {}, offset: {}, min: {}, max: {}, unit: \"{}\", choices: &[{}], comment: if cfg!(feature = \"comments\") {{ \"{}\" }} else {{ \"\" }} }},",
        m.msg.name,
        s.name,
        s.start_bit,
        s.size,
        si.signed,
        lit(s.factor),
        lit(s.offset),
        lit(si.min),
        lit(si.max),
        esc(&s.unit),
        choice_lits.join(", "),
        esc(si.comment),
    )
}

/// The enum of a signal's value table, keeping unknown values.
fn value_table_enum(m: &MsgInfo, si: &SigInfo, type_name: &str) -> String {
    let (s, min, max) = (si.s, si.min, si.max);
    let raw_ty = if si.signed { "i64" } else { "u64" };
    let mut var_defs = String::new();
    let mut from_arms = String::new();
    let mut to_arms = String::new();
    let mut name_arms = String::new();
    for c in si.choices {
        if (c.id as f64) < min || (c.id as f64) > max {
            fail(&format!("{}.{}: value {} ({}) is outside [{min}, {max}]", m.msg.name, s.name, c.id, c.description));
        }
        let v = camel(&c.description);
        writeln!(var_defs, "    /// `{}` = {}\n    {v},", c.description, c.id).unwrap();
        writeln!(from_arms, "            {} => Self::{v},", c.id).unwrap();
        writeln!(to_arms, "            Self::{v} => {},", c.id).unwrap();
        writeln!(name_arms, "            Self::{v} => Some(\"{}\"),", esc(&c.description)).unwrap();
    }
    format!(
        "/// Value table of `{}.{}`.\n#[derive(Clone, Copy, Debug, PartialEq, Eq)]\npub enum {type_name} {{\n{var_defs}    /// A raw value the value table does not name.\n    Unknown({raw_ty}),\n}}\n\
         impl {type_name} {{\n    /// From the raw signal value; unnamed values are kept.\n    pub const fn from_raw(raw: {raw_ty}) -> Self {{\n        match raw {{\n{from_arms}            other => Self::Unknown(other),\n        }}\n    }}\n\
         \x20   /// The raw signal value.\n    pub const fn raw(self) -> {raw_ty} {{\n        match self {{\n{to_arms}            Self::Unknown(raw) => raw,\n        }}\n    }}\n\
         \x20   /// The value table's name for this value.\n    pub const fn name(self) -> Option<&'static str> {{\n        match self {{\n{name_arms}            Self::Unknown(_) => None,\n        }}\n    }}\n}}\n",
        m.msg.name, s.name
    )
}

/// The signal's getter and setters on its message's struct.
fn accessor(si: &SigInfo) -> String {
    let s = si.s;
    let doc = format!(
        "    /// `{}`: {} ({}|{}@1{} ({},{}) [{}|{}] \"{}\")\n",
        s.name,
        si.comment,
        s.start_bit,
        s.size,
        if si.signed { "-" } else { "+" },
        s.factor,
        s.offset,
        si.min,
        si.max,
        s.unit
    );
    let (fname, spec_ref, codec_ref, name, min, max) =
        (&si.fname, &si.spec_ref, &si.codec_ref, &s.name, si.min, si.max);
    let get = if si.signed { "get_signed" } else { "get_unsigned" };
    match &si.kind {
        Kind::Enum { type_name } => format!(
            "{doc}    pub fn {fname}(&self) -> {type_name} {{\n        {type_name}::from_raw({codec_ref}.{get}(&self.raw))\n    }}\n\
             \x20   /// Sets `{name}`. Every named value lies in the signal's range (checked when\n    /// this was generated); an `Unknown` value outside it saturates into it.\n    pub fn set_{fname}(&mut self, value: {type_name}) -> &mut Self {{\n        {codec_ref}.set_physical_saturating(&mut self.raw, value.raw() as f64);\n        self\n    }}\n\
             \x20   /// Sets `{name}`; an `Unknown` value outside the signal's range is refused.\n    pub fn try_set_{fname}(&mut self, value: {type_name}) -> Result<&mut Self, SignalError> {{\n        {spec_ref}.set_raw_checked(&mut self.raw, value.raw() as i64)?;\n        Ok(self)\n    }}\n"
        ),
        Kind::Bool => format!(
            "{doc}    pub fn {fname}(&self) -> bool {{\n        {codec_ref}.get_unsigned(&self.raw) != 0\n    }}\n\
             \x20   /// Sets `{name}`.\n    pub fn set_{fname}(&mut self, value: bool) -> &mut Self {{\n        {codec_ref}.set_raw_unchecked(&mut self.raw, value as i64);\n        self\n    }}\n"
        ),
        Kind::Int { ty } => format!(
            "{doc}    pub fn {fname}(&self) -> {ty} {{\n        {codec_ref}.{get}(&self.raw) as {ty}\n    }}\n\
             \x20   /// Sets `{name}`, refusing a value outside its DBC range.\n    pub fn set_{fname}(&mut self, value: {ty}) -> Result<&mut Self, SignalError> {{\n        {spec_ref}.set_raw_checked(&mut self.raw, value as i64)?;\n        Ok(self)\n    }}\n\
             \x20   /// Sets `{name}`, saturating into its DBC range [{min}, {max}].\n    pub fn set_{fname}_saturating(&mut self, value: {ty}) -> &mut Self {{\n        {codec_ref}.set_physical_saturating(&mut self.raw, value as f64);\n        self\n    }}\n"
        ),
        Kind::Float { ty } => format!(
            "{doc}    pub fn {fname}(&self) -> {ty} {{\n        {codec_ref}.get_physical(&self.raw) as {ty}\n    }}\n\
             \x20   /// Sets `{name}` (rounded to its resolution), refusing NaN and values outside its DBC range.\n    pub fn set_{fname}(&mut self, value: {ty}) -> Result<&mut Self, SignalError> {{\n        {spec_ref}.set_physical(&mut self.raw, value as f64)?;\n        Ok(self)\n    }}\n\
             \x20   /// Sets `{name}`, saturating into its DBC range [{min}, {max}] (NaN: the value nearest 0).\n    pub fn set_{fname}_saturating(&mut self, value: {ty}) -> &mut Self {{\n        {codec_ref}.set_physical_saturating(&mut self.raw, value as f64);\n        self\n    }}\n\
             \x20   /// The least value of `{name}` in the DBC.\n    pub const {upper}_MIN: {ty} = {min_lit};\n\
             \x20   /// The greatest value of `{name}` in the DBC.\n    pub const {upper}_MAX: {ty} = {max_lit};\n",
            upper = fname.to_uppercase(),
            min_lit = lit(min),
            max_lit = lit(max),
        ),
    }
}

/// The message's `MessageSpec` table.
/// The name of a message's constant array of signal table entries.
fn signals_name(m: &MsgInfo) -> String {
    format!("{}_SIGNALS", m.spec_name.trim_end_matches("_SPEC"))
}

/// The name of a message's array of signal codecs (the accessors' table).
fn codecs_name(m: &MsgInfo) -> String {
    format!("{}_CODECS", m.spec_name.trim_end_matches("_SPEC"))
}

/// The name of a message's generated range check.
fn in_range_fn(m: &MsgInfo) -> String {
    format!("{}_in_range", m.spec_name.trim_end_matches("_SPEC").to_lowercase())
}

fn message_spec(m: &MsgInfo, sig_specs: &str) -> String {
    let send = if m.send_type == 1 { "SendType::Event" } else { "SendType::Cyclic" };
    let signals = signals_name(m);
    let n = m.msg.signals.len();
    let codec_list = (0..n).map(|i| format!("{signals}[{i}].codec()")).collect::<Vec<_>>().join(", ");
    // per signal: its limits as a constant, its field, two comparisons
    let checks: Vec<String> = m
        .msg
        .signals
        .iter()
        .map(|s| {
            let signed = s.value_type == ValueType::Signed;
            let (min, max) = (num(&s.min), num(&s.max));
            let (f, o) = (lit(s.factor), lit(s.offset));
            let lim = format!("SignalLimits::of({}, {signed}, {f}, {o}, {}, {})", s.size, lit(min), lit(max));
            format!("SignalLimits::field_in(w, {}, {}, {signed}, const {{ {lim} }})", s.start_bit, s.size)
        })
        .collect();
    format!(
        "/// The signals of `{name}`, in DBC order.\nstatic {signals}: [SignalSpec; {n}] = [\n{sig_specs}];\n\
         /// Their layouts and scalings alone, for the accessors.\nstatic {codecs}: [SignalCodec; {n}] = [{codec_list}];\n\
         /// Whether every signal of `{name}` is inside its range: `check_ranges`' loop with the layouts and limits as constants.\n#[inline]\nfn {in_range}(data: &[u8; 8]) -> bool {{\n    let w = u64::from_le_bytes(*data);\n    {checks}\n}}\n\
         /// Layout of `{name}` (ID {raw_id:#x}).\npub static {spec_name}: MessageSpec = MessageSpec {{\n    name: \"{name}\",\n    id: {raw_id:#x},\n    dlc: 8,\n    transmitter: \"{transmitter}\",\n    receivers: &[{receivers}],\n    cycle_time_ms: {cycle},\n    send_type: {send},\n    e2e: {e2e},\n    comment: if cfg!(feature = \"comments\") {{ \"{comment}\" }} else {{ \"\" }},\n    signals: &{signals},\n    in_range: {in_range},\n}};\n",
        in_range = in_range_fn(m),
        codecs = codecs_name(m),
        checks = if checks.is_empty() { "let _ = w;\n    true".to_string() } else { checks.join("\n        && ") },
        name = m.msg.name,
        raw_id = m.raw_id,
        spec_name = m.spec_name,
        transmitter = m.transmitter,
        receivers = m.receivers,
        cycle = m.cycle,
        e2e = m.e2e,
        comment = esc(m.comment),
    )
}

/// The message's struct over its payload, with its signals' accessors.
fn message_struct(m: &MsgInfo, accessors: &str) -> String {
    format!(
        "/// `{name}` (ID {raw_id:#x}, {cycle} ms, from {transmitter}): {comment}\n#[derive(Clone, Copy, PartialEq, Eq)]\npub struct {ty} {{\n    raw: [u8; 8],\n}}\n\
         impl Default for {ty} {{\n    fn default() -> Self {{\n        Self {{ raw: [0; 8] }}\n    }}\n}}\n\
         impl core::fmt::Debug for {ty} {{\n    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {{\n        f.debug_tuple(\"{ty}\").field(&self.raw).finish()\n    }}\n}}\n\
         #[allow(clippy::unnecessary_cast, clippy::cast_lossless)]\nimpl {ty} {{\n    /// This message's table entry.\n    pub const SPEC: &'static MessageSpec = &{spec_name};\n    /// Its CAN ID (11 bit).\n    pub const ID: u16 = {raw_id:#x};\n\
         \x20   /// Its cycle time, ms (0: sent on events).\n    pub const CYCLE_TIME_MS: u16 = {cycle};\n\
         \x20   /// Its E2E Profile 11 parameters, where it is protected.\n    pub const E2E: Option<E2eConfig> = {e2e};\n\
         \x20   /// Whether every signal of a payload is inside its range ([`MessageSpec::check_ranges`] without naming the signal).\n    #[inline]\n    pub fn in_range(data: &[u8; 8]) -> bool {{\n        {in_range}(data)\n    }}\n\
         \x20   /// All signals zero.\n    pub const fn new() -> Self {{\n        Self {{ raw: [0; 8] }}\n    }}\n\
         \x20   /// From a payload; refuses any length other than 8.\n    pub fn from_bytes(data: &[u8]) -> Result<Self, DecodeError> {{\n        match <[u8; 8]>::try_from(data) {{\n            Ok(raw) => Ok(Self {{ raw }}),\n            Err(_) => Err(DecodeError::Dlc {{ message: \"{name}\", expected: 8, got: data.len() }}),\n        }}\n    }}\n\
         \x20   /// The payload.\n    pub const fn as_bytes(&self) -> &[u8; 8] {{\n        &self.raw\n    }}\n\
         \x20   /// The payload, for E2E protection.\n    pub fn as_bytes_mut(&mut self) -> &mut [u8; 8] {{\n        &mut self.raw\n    }}\n{accessors}}}\n\n",
        name = m.msg.name,
        raw_id = m.raw_id,
        cycle = m.cycle,
        transmitter = m.transmitter,
        comment = m.comment.replace('\n', " "),
        ty = m.ty,
        spec_name = m.spec_name,
        e2e = m.e2e,
        in_range = in_range_fn(m),
    )
}

/// The `Message` enum over every message, and the `MESSAGES` list.
fn message_enum(variants: &[String], all_specs: &[String]) -> String {
    let mut v_defs = String::new();
    let mut decode_arms = String::new();
    let mut spec_arms = String::new();
    let mut id_arms = String::new();
    let mut e2e_arms = String::new();
    let mut bytes_arms = String::new();
    let mut bytes_mut_arms = String::new();
    let mut from_impls = String::new();
    for v in variants {
        writeln!(v_defs, "    /// See [`{v}`].\n    {v}({v}),").unwrap();
        writeln!(decode_arms, "            {v}::ID => {v}::from_bytes(data).map(Message::{v}),").unwrap();
        writeln!(spec_arms, "            Message::{v}(_) => {v}::SPEC,").unwrap();
        writeln!(id_arms, "            Message::{v}(_) => {v}::ID,").unwrap();
        writeln!(e2e_arms, "            Message::{v}(_) => {v}::E2E,").unwrap();
        writeln!(bytes_arms, "            Message::{v}(m) => m.as_bytes(),").unwrap();
        writeln!(bytes_mut_arms, "        Message::{v}(m) => m.as_bytes_mut(),").unwrap();
        writeln!(
            from_impls,
            "impl From<{v}> for Message {{\n    fn from(m: {v}) -> Self {{\n        Message::{v}(m)\n    }}\n}}"
        )
        .unwrap();
    }
    format!(
        "/// Every message of the DBC.\n#[derive(Clone, Copy, Debug, PartialEq, Eq)]\npub enum Message {{\n{v_defs}}}\n\
         /// The payload of any message, mutably.\npub fn bytes_mut(m: &mut Message) -> &mut [u8; 8] {{\n    match m {{\n{bytes_mut_arms}    }}\n}}\n\
         impl Message {{\n    /// Decodes a data frame by its 11-bit ID; checks the length, nothing else.\n    pub fn decode_standard(id: u16, data: &[u8]) -> Result<Self, DecodeError> {{\n        match id {{\n{decode_arms}            other => Err(DecodeError::UnknownId(other as u32)),\n        }}\n    }}\n\
         \x20   /// This message's table entry.\n    pub fn spec(&self) -> &'static MessageSpec {{\n        match self {{\n{spec_arms}        }}\n    }}\n\
         \x20   /// Its CAN ID (the table entry's, as a constant per message: code that needs only this does not link the tables).\n    pub fn id(&self) -> u16 {{\n        match self {{\n{id_arms}        }}\n    }}\n\
         \x20   /// Its E2E parameters, where it is protected (a constant per message, as [`Message::id`]).\n    pub fn e2e(&self) -> Option<E2eConfig> {{\n        match self {{\n{e2e_arms}        }}\n    }}\n\
         \x20   /// The payload.\n    pub fn as_bytes(&self) -> &[u8; 8] {{\n        match self {{\n{bytes_arms}        }}\n    }}\n}}\n{from_impls}\n\
         /// Every message's table entry, in DBC order.\npub static MESSAGES: &[&MessageSpec] = &[{}];\n",
        all_specs.iter().map(|s| format!("&{s}")).collect::<Vec<_>>().join(", ")
    )
}
