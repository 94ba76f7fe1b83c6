//! The A2L `hev a2l` writes, read by an independent parser (a2lfile, the
//! library of a2ltool) in strict mode: no error, no warning, nothing its
//! consistency check finds; each value where the ECU's XCP slave serves it.
use hev_ecu::calmeas::{self, EXT_CALIBRATION, EXT_MEASUREMENT};

#[test]
fn a2lfile_reads_it_strictly_and_finds_every_value_at_the_slaves_address() {
    let text = hev_host::a2l::write("hev 0.1.0 commit test");
    let (a2l, warnings) = a2lfile::load_from_string(&text, None, true).unwrap_or_else(|e| panic!("{e}"));
    assert!(warnings.is_empty(), "{warnings:?}");
    let problems = a2l.check();
    assert!(problems.is_empty(), "{problems:?}");
    let module = &a2l.project.module[0];
    let mod_par = module.mod_par.as_ref().unwrap();
    assert_eq!(mod_par.epk.as_ref().unwrap().identifier, "hev 0.1.0 commit test");
    assert_eq!(mod_par.addr_epk[0].address, calmeas::EPK_ADDR);
    let mut measured = 0;
    let mut calibrated = 0;
    for f in calmeas::fields() {
        if f.ext == EXT_MEASUREMENT {
            let m = module.measurement.get(f.did.name).unwrap_or_else(|| panic!("{}", f.did.name));
            assert_eq!(m.ecu_address.as_ref().unwrap().address, f.addr, "{}", f.did.name);
            assert_eq!(m.ecu_address_extension.as_ref().unwrap().extension, i16::from(f.ext));
            measured += 1;
        } else {
            assert_eq!(f.ext, EXT_CALIBRATION);
            let c = module.characteristic.get(f.did.name).unwrap_or_else(|| panic!("{}", f.did.name));
            assert_eq!(c.address, f.addr, "{}", f.did.name);
            if let (Some(lo), Some(hi)) = (f.did.min, f.did.max) {
                assert_eq!((c.lower_limit, c.upper_limit), (lo, hi), "{}", f.did.name);
            }
            calibrated += 1;
        }
    }
    assert_eq!(module.measurement.len(), measured);
    assert_eq!(module.characteristic.len(), calibrated);
    assert!(measured >= 20, "{measured} measurements");
}

#[test]
fn a_broken_a2l_is_what_the_check_above_would_see() {
    // the parser is not lenient: a CHARACTERISTIC naming a record layout
    // that is not there is found, and a block left open refused
    let text = hev_host::a2l::write("x").replacen("RECORD_LAYOUT RL_FLOAT32 ", "RECORD_LAYOUT RL_GONE ", 1);
    let (a2l, _) = a2lfile::load_from_string(&text, None, true).unwrap();
    assert!(!a2l.check().is_empty());
    let cut = hev_host::a2l::write("x").replacen("/end MODULE", "", 1);
    assert!(a2lfile::load_from_string(&cut, None, true).is_err());
}
