//! `hev diag`: a UDS tester (ISO 14229-1 over ISO-TP) for the ECU, on a
//! SocketCAN interface or on a rig in this process; names, units, DTC codes
//! and status bits from the ECU's own tables (`dbc/diagnostics.toml`).
use hev_ecu::diag::{DIDS, DidGroup, DidSpec};
use hev_ecu::isotp;
use hev_plant::VehicleParams;
use hev_sim::bus::{FaultConfig, FaultInjector};
use hev_sim::closed_loop::Rig;
use hev_sim::diag_tester::DiagTester;
use hev_sim::driver_node::DriverInputs;
use hev_sim::scenario::Scenario;
use hev_sim::uds_client::{CanTransport, Client, ClientError, InProcess, Transport, did_by_name, encode, status_names};

use crate::error::CliError;

/// Reads and clears DTCs with their freeze frames, reads and writes DIDs
/// by name, sessions, reset, unlock: UDS on 0x7E0/0x7E8.
///
/// On `--can IF` it talks to whatever ECU is there (`hev ecu`, the
/// firmware image through slcand); `--in-process SCENARIO` runs the rig
/// (ECU and plant) for `--at` seconds of the scenario first. Exit status:
/// 0 done, 1 the ECU refused (a negative response, printed with its name)
/// or did not answer, 2 a DID, a value or an option it does not know.
#[derive(clap::Args)]
pub struct Args {
    /// The interface (e.g. vcan0).
    #[arg(long, conflicts_with = "in_process")]
    can: Option<String>,
    /// No bus: the ECU and the plant in this process, on SCENARIO (a
    /// built-in name or a file).
    #[arg(long, value_name = "SCENARIO")]
    in_process: Option<String>,
    /// In process: seconds of the scenario to run before the request.
    #[arg(long, default_value_t = 0.0)]
    at: f64,
    /// In process: every frame to the ECU lost from START to END seconds
    /// (e.g. 5:5.2), as a cut wire: its timeouts and DTCs to read after.
    #[arg(long, value_name = "START:END", value_parser = window)]
    blackout: Option<(f64, f64)>,
    /// Block size the tester asks of a long response (0: all at once).
    #[arg(long, default_value_t = 0)]
    bs: u8,
    /// STmin the tester asks of a long response, ms (0-127).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u8).range(0..=127))]
    stmin_ms: u8,
    /// How long to wait for a response, ms.
    #[arg(long, default_value_t = 5000)]
    timeout_ms: u64,
    #[command(subcommand)]
    what: What,
}

#[derive(clap::Subcommand)]
enum What {
    /// List the ECU's data identifiers (no bus needed).
    Dids {
        /// As docs/diagnostics.md: the DIDs and the DTCs, Markdown.
        #[arg(long)]
        markdown: bool,
    },
    /// Read data identifiers by name or number (0x22).
    Read {
        /// Names (e.g. Soc VehicleSpeed) or numbers (0x0101).
        #[arg(required = true)]
        dids: Vec<String>,
    },
    /// Write a data identifier (0x2E): the extended session first, and for
    /// a calibration field SecurityAccess with the bench key.
    Write {
        /// Its name or number.
        did: String,
        /// The value: a number, a value's name, or a string.
        value: String,
    },
    /// The DTCs (0x19 0x02), each with its freeze frame and extended data.
    Dtcs {
        /// The status mask (ISO 14229-1, D.2): 0xFF all stored, 0x08 confirmed.
        #[arg(long, default_value = "0xFF", value_parser = hex_u8)]
        mask: u8,
    },
    /// Clear every DTC (0x14, all groups).
    Clear,
    /// Enter a session (0x10).
    Session {
        /// default or extended.
        #[arg(value_parser = ["default", "extended"])]
        which: String,
    },
    /// Reset the ECU (0x11, hard unless --soft).
    Reset {
        /// A soft reset (0x03) instead of a hard one.
        #[arg(long)]
        soft: bool,
    },
    /// The extended session, then SecurityAccess (0x27) with the bench key.
    Unlock,
    /// Provision the ECU's SecOC keys from a key file (`hev keys new`):
    /// RoutineControl 0x31, RID 0x0202, unlocked with the bench key, as an
    /// end-of-line tool does. Prints the trip the ECU moved to; the keys
    /// are never read back.
    SecocProvision {
        /// The key file.
        keys: std::path::PathBuf,
    },
    /// Any request, in hex (e.g. 19 02 FF); prints the response.
    Raw {
        /// The request's bytes.
        #[arg(required = true)]
        bytes: Vec<String>,
    },
}

fn window(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s.split_once(':').ok_or_else(|| format!("{s:?} is not START:END (seconds)"))?;
    let (a, b): (f64, f64) = (
        a.parse().map_err(|_| format!("{a:?} is not a number"))?,
        b.parse().map_err(|_| format!("{b:?} is not a number"))?,
    );
    if !(a.is_finite() && b.is_finite() && 0.0 <= a && a < b) {
        return Err(format!("{s:?}: want 0 <= START < END"));
    }
    Ok((a, b))
}

fn hex_u8(s: &str) -> Result<u8, String> {
    let h = s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")).unwrap_or(s);
    u8::from_str_radix(h, 16).map_err(|_| format!("{s:?} is not a byte in hex"))
}

fn client_error(e: ClientError) -> CliError {
    match e {
        ClientError::Usage(m) => CliError::Usage(m),
        e => CliError::Diag(e.to_string()),
    }
}

/// Runs it.
pub fn exec(a: Args) -> Result<(), CliError> {
    if let What::Dids { markdown } = a.what {
        if markdown {
            print!("{}", markdown_tables())
        } else {
            list_dids()
        }
        return Ok(());
    }
    let cfg = isotp::Config { block_size: a.bs, st_min: a.stmin_ms, ..isotp::Config::default() };
    if let Some(iface) = &a.can {
        let bus = hev_host::socket::SocketBus::open(
            iface,
            hev_host::socket::Accept::Node("TESTER"),
            hev_host::socket::Wait::NonBlocking,
        )
        .map_err(hev_host::HostError::from)?;
        let mut c = Client::new(CanTransport::new(bus, cfg));
        c.timeout_ms = a.timeout_ms;
        return run(&mut c, &a.what).map_err(client_error);
    }
    let Some(name) = a.in_process.as_deref() else {
        return Err(CliError::Usage("hev diag needs --can IF or --in-process SCENARIO".into()));
    };
    let sc = Scenario::load(name)?;
    let params = VehicleParams::paper();
    let mut rig = Rig::with_ecu_bus(&params, sc.initial_soc_pct, |p| FaultInjector::new(p, FaultConfig::default(), 1))?;
    rig.ecu
        .ecu
        .set_identity(hev_ecu::diag::Identity { software_version: crate::SOFTWARE_VERSION, ..Default::default() });
    let lost = FaultConfig { burst_ppm: 1_000_000, burst_len: 1, ..FaultConfig::default() };
    while (rig.time_ms() as f64) < a.at * 1000.0 {
        let t_s = rig.time_ms() as f64 / 1000.0;
        let dark = a.blackout.is_some_and(|(s, e)| (s..e).contains(&t_s));
        rig.ecu.can().set_config(if dark { lost } else { FaultConfig::default() });
        let i = DriverInputs::from_scenario(&sc, t_s);
        rig.tick(Some(&i))?;
    }
    rig.ecu.can().set_config(FaultConfig::default());
    let driver = Some(DriverInputs::from_scenario(&sc, rig.time_ms() as f64 / 1000.0));
    let tester = DiagTester::new(rig.port(), cfg);
    let mut c = Client::new(InProcess { rig: &mut rig, tester, driver });
    c.timeout_ms = a.timeout_ms;
    run(&mut c, &a.what).map_err(client_error)
}

fn list_dids() {
    println!("{:<6} {:<26} {:<6} {:>5} {:<6} {:<14} unit", "did", "name", "type", "bytes", "access", "group");
    for d in DIDS {
        let ty = format!("{:?}", d.ty).to_lowercase();
        let group = format!("{:?}", d.group).to_lowercase();
        let access = if d.writable { "write" } else { "read" };
        println!("0x{:04X} {:<26} {:<6} {:>5} {:<6} {:<14} {}", d.id, d.name, ty, d.len, access, group, d.unit);
    }
}

/// docs/diagnostics.md: the DIDs and DTCs of `dbc/diagnostics.toml`, as
/// the ECU's tables hold them.
fn markdown_tables() -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let _ = writeln!(o, "# Diagnostics: data identifiers and DTCs\n");
    let _ = writeln!(
        o,
        "Generated by `hev diag dids --markdown` from the ECU's tables, which `ecu/build.rs` makes from\n`dbc/diagnostics.toml`; tests/test_cli.py fails if this file differs. UDS (ISO 14229-1) over\nISO-TP (ISO 15765-2): requests on 0x7E0 (0x7DF functional), responses on 0x7E8. Values are\nbig-endian; f32 is an IEEE 754 single; ascii is padded with spaces.\n"
    );
    let _ = writeln!(o, "## Data identifiers (0x22, 0x2E)\n");
    let _ = writeln!(o, "| DID | name | type | bytes | unit | access | range | values | what |");
    let _ = writeln!(o, "|---|---|---|---|---|---|---|---|---|");
    for d in DIDS {
        let access = match (d.writable, d.group) {
            (false, _) => "read",
            (true, DidGroup::Calibration) => "write: extended, unlocked",
            (true, _) => "write: extended",
        };
        let range = match (d.min, d.max) {
            (Some(a), Some(b)) => format!("{a} .. {b}"),
            _ => String::new(),
        };
        let values: Vec<String> = d.values.iter().enumerate().map(|(i, v)| format!("{i} {v}")).collect();
        let _ = writeln!(
            o,
            "| 0x{:04X} | {} | {} | {} | {} | {access} | {range} | {} | {} |",
            d.id,
            d.name,
            format!("{:?}", d.ty).to_lowercase(),
            d.len,
            d.unit,
            values.join(", "),
            d.text.replace('|', "\\|")
        );
    }
    let _ = writeln!(o, "\n## DTCs (0x19, 0x14)\n");
    let _ = writeln!(
        o,
        "Three bytes each (DTCFormatIdentifier 0x00, SAE J2012-DA format 00): the J2012 code and its failure type byte.\nThe freeze frame is snapshot record 0x01 (DIDs {}); extended data record 0x01 holds the occurrence counter (u16),\nthe aging counter and its threshold (u8 each), the last occurrence (u32 ms) and the CAN ID behind it (u16).\n",
        hev_ecu::diag::SNAPSHOT_DIDS.iter().map(|i| format!("0x{i:04X}")).collect::<Vec<_>>().join(", ")
    );
    let _ = writeln!(o, "| DTC | bytes | ECU name | what |");
    let _ = writeln!(o, "|---|---|---|---|");
    for d in hev_ecu::diag::DTCS {
        let _ = writeln!(o, "| {}-{:02X} | 0x{:06X} | {:?} | {} |", d.code, d.number & 0xFF, d.number, d.dtc, d.text);
    }
    o
}

fn run<T: Transport>(c: &mut Client<T>, what: &What) -> Result<(), ClientError> {
    match what {
        What::SecocProvision { keys } => {
            let k = hev_sim::keys::load(keys).map_err(|e| ClientError::Usage(e.to_string()))?;
            let trip = c.provision_secoc(&k)?;
            println!("SecOC keys from {} provisioned: trip counter {trip}", keys.display());
        }
        What::Dids { .. } => list_dids(),
        What::Read { dids } => {
            let specs: Vec<&'static DidSpec> = dids.iter().map(|n| did_by_name(n)).collect::<Result<_, _>>()?;
            for (d, v) in c.read(&specs)? {
                println!("{} (0x{:04X}) = {v}", d.name, d.id);
            }
        }
        What::Write { did, value } => {
            let d = did_by_name(did)?;
            if !d.writable {
                return Err(ClientError::Usage(format!("{} (0x{:04X}) is read only", d.name, d.id)));
            }
            let bytes = encode(d, value)?;
            if d.group == DidGroup::Calibration {
                c.unlock()?;
            } else {
                c.session(true)?;
            }
            c.write(d, &bytes)?;
            let v = c.read(&[d])?;
            for (d, v) in v {
                println!("{} (0x{:04X}) = {v}", d.name, d.id);
            }
        }
        What::Dtcs { mask } => {
            let dtcs = c.dtcs(*mask)?;
            if dtcs.is_empty() {
                println!("no DTCs with status mask 0x{mask:02X}");
            }
            for d in dtcs {
                let (name, text) = d.spec.map_or(("?".to_string(), ""), |s| (format!("{:?}", s.dtc), s.text));
                println!(
                    "{} {name}: status 0x{:02X} ({}) {text}",
                    d.code(),
                    d.status,
                    status_names(d.status).join(", ")
                );
                if !d.snapshot.is_empty() {
                    let ff: Vec<String> = d.snapshot.iter().map(|(s, v)| format!("{} {v}", s.name)).collect();
                    println!("  freeze frame: {}", ff.join(", "));
                }
                if let Some((n, aging, threshold, last_ms, can_id)) = d.extended {
                    println!(
                        "  occurrences {n}, aging {aging} of {threshold} operation cycles, last at {last_ms} ms, CAN ID 0x{can_id:03X}"
                    );
                }
            }
        }
        What::Clear => {
            c.clear()?;
            println!("DTCs cleared");
        }
        What::Session { which } => {
            c.session(which == "extended")?;
            println!("{which} session");
        }
        What::Reset { soft } => {
            c.reset(!soft)?;
            println!("{} reset", if *soft { "soft" } else { "hard" });
        }
        What::Unlock => {
            c.unlock()?;
            println!("unlocked (extended session, SecurityAccess level 1)");
        }
        What::Raw { bytes } => {
            let req = bytes
                .iter()
                .flat_map(|w| {
                    w.as_bytes().chunks(2).map(|p| String::from_utf8_lossy(p).to_string()).collect::<Vec<_>>()
                })
                .map(|h| u8::from_str_radix(&h, 16).map_err(|_| ClientError::Usage(format!("{h:?} is not a hex byte"))))
                .collect::<Result<Vec<u8>, _>>()?;
            let r = c.transport.exchange(&req, c.timeout_ms)?;
            let hex: Vec<String> = r.iter().map(|b| format!("{b:02X}")).collect();
            println!("{}", hex.join(" "));
            if let [0x7F, _, nrc] = r.as_slice() {
                return Err(ClientError::Negative { service: req.first().copied().unwrap_or(0), nrc: *nrc });
            }
        }
    }
    Ok(())
}
