//! The ECU's A2L (ASAM MCD-2 MC, ASAP2 1.7.1): what a calibration tool
//! (CANape, INCA, pyxcp with pya2ldb) needs to measure and calibrate the
//! running ECU over XCP on CAN. Written from the same layout the ECU's XCP
//! slave serves (`hev_ecu::calmeas`, from `dbc/diagnostics.toml`), so the
//! two cannot disagree:
//! - a MEASUREMENT for each live value (extension 0), a CHARACTERISTIC for
//!   each calibration field (extension 1), with its unit, its bounds (a
//!   calibration field's are the DID's min and max), a COMPU_VTAB where it
//!   has named values;
//! - MOD_PAR: the EPK and its address, the two memory segments (the
//!   calibration one with its working and reference pages);
//! - IF_DATA XCP: the protocol layer, dynamic DAQ with its one event (the
//!   10 ms task, 1 µs timestamps), XCP_ON_CAN with the DBC's two IDs.
//!
//! No A2ML block: the IF_DATA is written as the ASAM XCP A2ML describes it,
//! and a tool that carries its own A2ML (all do) reads it with that.
use std::fmt::Write as _;

use hev_ecu::calmeas::{self, EPK_ADDR, EVENT_NAME, EXT_CALIBRATION, EXT_MEASUREMENT, Field};
use hev_ecu::diag::DidType;
use hev_ecu::xcp::{self, daq};

/// A name the A2L may use for an identifier: letters, digits, `_`, `.`.
fn ident(s: &str) -> String {
    s.chars().map(|c| if c.is_ascii_alphanumeric() || c == '_' || c == '.' { c } else { '_' }).collect()
}

/// A string as the A2L writes it: in quotes, a quote or a backslash in it
/// escaped with a backslash, on one line.
fn quoted(s: &str) -> String {
    let mut q = String::with_capacity(s.len() + 2);
    q.push('"');
    for c in s.chars() {
        match c {
            '"' | '\\' => {
                q.push('\\');
                q.push(c);
            }
            '\n' | '\r' => q.push(' '),
            c => q.push(c),
        }
    }
    q.push('"');
    q
}

/// The A2L data type of a field.
fn datatype(f: &Field) -> &'static str {
    match f.did.ty {
        DidType::U8 => "UBYTE",
        DidType::U16 => "UWORD",
        DidType::U32 => "ULONG",
        _ => "FLOAT32_IEEE",
    }
}

/// A field's type's own limits.
fn type_limits(f: &Field) -> (f64, f64) {
    match f.did.ty {
        DidType::U8 => (0.0, 255.0),
        DidType::U16 => (0.0, 65535.0),
        DidType::U32 => (0.0, 4_294_967_295.0),
        _ => (-3.4e38, 3.4e38),
    }
}

/// A number as the A2L writes it.
fn num(x: f64) -> String {
    if x == x.trunc() && x.abs() < 1e15 { format!("{x:.0}") } else { format!("{x:e}") }
}

/// The record layout of a CHARACTERISTIC of this field's type.
fn record_layout(f: &Field) -> &'static str {
    match f.did.ty {
        DidType::U8 => "RL_UBYTE",
        DidType::U16 => "RL_UWORD",
        DidType::U32 => "RL_ULONG",
        _ => "RL_FLOAT32",
    }
}

/// The conversion of a field: its value table's, or the identity.
fn conversion(f: &Field) -> String {
    if f.did.values.is_empty() { "CM_IDENTICAL".to_string() } else { format!("CM_{}", ident(f.did.name)) }
}

/// The A2L text for an ECU whose EPK (its build's identification, GET_ID
/// 0 and `ADDR_EPK`) is `epk`.
pub fn write(epk: &str) -> String {
    let mut o = String::new();
    let fields: Vec<Field> = calmeas::fields().collect();
    let w = &mut o;
    let _ = writeln!(
        w,
        "/* The hev rig's ECU for XCP on CAN: written by `hev a2l` from dbc/diagnostics.toml. Do not edit. */"
    );
    let _ = writeln!(w, "ASAP2_VERSION 1 71");
    let _ = writeln!(w, "/begin PROJECT {} \"HEV hardware-in-the-loop rig\"", calmeas::A2L_NAME);
    let _ = writeln!(w, "  /begin HEADER \"The hybrid controller (Table 1: Charging, ICE only, Synergy)\"");
    let _ = writeln!(w, "    VERSION {}", quoted(epk));
    let _ = writeln!(w, "  /end HEADER");
    let _ = writeln!(w, "  /begin MODULE HEV_ECU \"The hybrid controller\"");
    write_mod_par(w, epk);
    let _ = writeln!(w, "    /begin MOD_COMMON \"Intel byte order, bytes aligned to 1\"");
    let _ = writeln!(w, "      BYTE_ORDER MSB_LAST");
    for a in ["ALIGNMENT_BYTE", "ALIGNMENT_WORD", "ALIGNMENT_LONG", "ALIGNMENT_FLOAT32_IEEE"] {
        let _ = writeln!(w, "      {a} 1");
    }
    let _ = writeln!(w, "    /end MOD_COMMON");
    write_if_data(w);
    let _ = writeln!(
        w,
        "    /begin COMPU_METHOD CM_IDENTICAL \"physical = internal\" IDENTICAL \"%12.4\" \"\" /end COMPU_METHOD"
    );
    for f in fields.iter().filter(|f| !f.did.values.is_empty()) {
        let n = ident(f.did.name);
        let _ = writeln!(
            w,
            "    /begin COMPU_METHOD CM_{n} {} TAB_VERB \"%3.0\" \"\"",
            quoted(&format!("{}'s names", f.did.name))
        );
        let _ = writeln!(w, "      COMPU_TAB_REF VT_{n}");
        let _ = writeln!(w, "    /end COMPU_METHOD");
        let _ = writeln!(w, "    /begin COMPU_VTAB VT_{n} \"\" TAB_VERB {}", f.did.values.len());
        for (k, v) in f.did.values.iter().enumerate() {
            let _ = writeln!(w, "      {k} {}", quoted(v));
        }
        let _ = writeln!(w, "    /end COMPU_VTAB");
    }
    for (name, ty) in
        [("RL_UBYTE", "UBYTE"), ("RL_UWORD", "UWORD"), ("RL_ULONG", "ULONG"), ("RL_FLOAT32", "FLOAT32_IEEE")]
    {
        let _ = writeln!(w, "    /begin RECORD_LAYOUT {name} FNC_VALUES 1 {ty} COLUMN_DIR DIRECT /end RECORD_LAYOUT");
    }
    for f in &fields {
        let (lo, hi) = type_limits(f);
        let text = quoted(if f.did.text.is_empty() { f.did.name } else { f.did.text });
        if f.ext == EXT_MEASUREMENT {
            let (lo, hi) = if f.did.values.is_empty() { (lo, hi) } else { (0.0, (f.did.values.len() - 1) as f64) };
            let _ = writeln!(
                w,
                "    /begin MEASUREMENT {} {text} {} {} 0 0 {} {}",
                ident(f.did.name),
                datatype(f),
                conversion(f),
                num(lo),
                num(hi)
            );
            let _ = writeln!(w, "      ECU_ADDRESS {:#x}", f.addr);
            let _ = writeln!(w, "      ECU_ADDRESS_EXTENSION {EXT_MEASUREMENT}");
        } else {
            let (lo, hi) = match (f.did.min, f.did.max) {
                (Some(a), Some(b)) => (a, b),
                _ if !f.did.values.is_empty() => (0.0, (f.did.values.len() - 1) as f64),
                _ => (lo, hi),
            };
            let _ = writeln!(
                w,
                "    /begin CHARACTERISTIC {} {text} VALUE {:#x} {} 0 {} {} {}",
                ident(f.did.name),
                f.addr,
                record_layout(f),
                conversion(f),
                num(lo),
                num(hi)
            );
            let _ = writeln!(w, "      ECU_ADDRESS_EXTENSION {EXT_CALIBRATION}");
        }
        if !f.did.unit.is_empty() {
            let _ = writeln!(w, "      PHYS_UNIT {}", quoted(f.did.unit));
        }
        let _ = writeln!(w, "      /* DID {:#06x} */", f.did.id);
        let _ = writeln!(w, "    /end {}", if f.ext == EXT_MEASUREMENT { "MEASUREMENT" } else { "CHARACTERISTIC" });
    }
    let _ = writeln!(w, "  /end MODULE");
    let _ = writeln!(w, "/end PROJECT");
    o
}

fn write_mod_par(w: &mut String, epk: &str) {
    let _ = writeln!(w, "    /begin MOD_PAR \"The ECU's memory as XCP addresses it: offsets, never pointers\"");
    let _ = writeln!(w, "      EPK {}", quoted(epk));
    let _ = writeln!(w, "      ADDR_EPK {EPK_ADDR:#x}");
    let _ = writeln!(
        w,
        "      /begin MEMORY_SEGMENT Measurement \"the live values, read only (extension 0)\" VARIABLES RAM INTERN 0x0 {:#x} -1 -1 -1 -1 -1 /end MEMORY_SEGMENT",
        calmeas::segment_len(EXT_MEASUREMENT)
    );
    let _ = writeln!(
        w,
        "      /begin MEMORY_SEGMENT Calibration \"the calibration (extension 1): page 0 working (RAM), page 1 reference (the stored record)\" DATA FLASH INTERN 0x0 {:#x} -1 -1 -1 -1 -1",
        calmeas::segment_len(EXT_CALIBRATION)
    );
    let _ = writeln!(w, "        /begin IF_DATA XCP");
    let _ = writeln!(w, "          /begin SEGMENT 0 2 {EXT_CALIBRATION} 0 0");
    let _ = writeln!(
        w,
        "            /begin CHECKSUM XCP_CRC_32 MAX_BLOCK_SIZE {:#x} /end CHECKSUM",
        xcp::MAX_CHECKSUM_BLOCK
    );
    let _ = writeln!(
        w,
        "            /begin PAGE 0 ECU_ACCESS_DONT_CARE XCP_READ_ACCESS_DONT_CARE XCP_WRITE_ACCESS_DONT_CARE 0 /end PAGE"
    );
    let _ = writeln!(
        w,
        "            /begin PAGE 1 ECU_ACCESS_NOT_ALLOWED XCP_READ_ACCESS_DONT_CARE XCP_WRITE_ACCESS_NOT_ALLOWED 0 /end PAGE"
    );
    let _ = writeln!(w, "          /end SEGMENT");
    let _ = writeln!(w, "        /end IF_DATA");
    let _ = writeln!(w, "      /end MEMORY_SEGMENT");
    let _ = writeln!(w, "    /end MOD_PAR");
}

fn write_if_data(w: &mut String) {
    let _ = writeln!(w, "    /begin IF_DATA XCP");
    // version 1.0 of the protocol layer; T1-T7 in ms; MAX_CTO, MAX_DTO
    let _ = writeln!(
        w,
        "      /begin PROTOCOL_LAYER 0x0100 2000 2000 0 0 0 0 0 {} {} BYTE_ORDER_MSB_LAST ADDRESS_GRANULARITY_BYTE",
        xcp::MAX_CTO,
        xcp::MAX_DTO
    );
    for c in [
        "GET_COMM_MODE_INFO",
        "GET_ID",
        "SET_REQUEST",
        "SET_MTA",
        "UPLOAD",
        "SHORT_UPLOAD",
        "BUILD_CHECKSUM",
        "DOWNLOAD",
        "SET_CAL_PAGE",
        "GET_CAL_PAGE",
        "GET_PAG_PROCESSOR_INFO",
        "COPY_CAL_PAGE",
        "CLEAR_DAQ_LIST",
        "SET_DAQ_PTR",
        "WRITE_DAQ",
        "SET_DAQ_LIST_MODE",
        "GET_DAQ_LIST_MODE",
        "START_STOP_DAQ_LIST",
        "START_STOP_SYNCH",
        "GET_DAQ_CLOCK",
        "GET_DAQ_PROCESSOR_INFO",
        "GET_DAQ_RESOLUTION_INFO",
        "GET_DAQ_EVENT_INFO",
        "FREE_DAQ",
        "ALLOC_DAQ",
        "ALLOC_ODT",
        "ALLOC_ODT_ENTRY",
    ] {
        let _ = writeln!(w, "        OPTIONAL_CMD {c}");
    }
    let _ = writeln!(w, "      /end PROTOCOL_LAYER");
    let _ = writeln!(
        w,
        "      /begin DAQ DYNAMIC {} {} 0 OPTIMISATION_TYPE_DEFAULT ADDRESS_EXTENSION_FREE IDENTIFICATION_FIELD_TYPE_ABSOLUTE GRANULARITY_ODT_ENTRY_SIZE_DAQ_BYTE {} NO_OVERLOAD_INDICATION",
        daq::MAX_DAQ,
        daq::EVENT_CHANNELS,
        daq::MAX_ODT_ENTRY_SIZE
    );
    let _ = writeln!(w, "        PRESCALER_SUPPORTED");
    let _ = writeln!(w, "        /begin TIMESTAMP_SUPPORTED 1 SIZE_DWORD UNIT_1US /end TIMESTAMP_SUPPORTED");
    // name, short name, channel, DAQ, most lists, cycle 10 in units of 1 ms (6), priority
    let _ = writeln!(
        w,
        "        /begin EVENT {} {} {} DAQ 0xFF 10 6 0 /end EVENT",
        quoted(EVENT_NAME),
        quoted(EVENT_NAME),
        daq::EVENT_10MS
    );
    let _ = writeln!(w, "      /end DAQ");
    let _ = writeln!(
        w,
        "      /begin XCP_ON_CAN 0x0100 CAN_ID_MASTER {:#x} CAN_ID_SLAVE {:#x} BAUDRATE 500000 MAX_DLC_REQUIRED /end XCP_ON_CAN",
        xcp::COMMAND_ID,
        xcp::RESPONSE_ID
    );
    let _ = writeln!(w, "    /end IF_DATA");
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_value_the_slave_serves_is_in_the_a2l_at_its_address() {
        let a2l = write("hev 0.1.0 commit test");
        for f in calmeas::fields() {
            let name = ident(f.did.name);
            let kind = if f.ext == EXT_MEASUREMENT { "MEASUREMENT" } else { "CHARACTERISTIC" };
            let at = a2l.find(&format!("/begin {kind} {name} ")).unwrap_or_else(|| panic!("{name}"));
            let block = &a2l[at..at + a2l[at..].find(&format!("/end {kind}")).unwrap()];
            assert!(block.contains(&format!("{:#x}", f.addr)), "{name}: {block}");
            assert!(block.contains(&format!("ECU_ADDRESS_EXTENSION {}", f.ext)), "{name}");
        }
        assert!(a2l.contains("EPK \"hev 0.1.0 commit test\"") && a2l.contains("ADDR_EPK 0x10000"));
        assert!(a2l.contains("CAN_ID_MASTER 0x7f0 CAN_ID_SLAVE 0x7f1"));
        assert_eq!(a2l.matches("/begin").count(), a2l.matches("/end").count());
        assert_eq!(quoted("a \"b\" \\"), "\"a \\\"b\\\" \\\\\"");
    }
}
