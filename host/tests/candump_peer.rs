//! `sim::candump` (the rig's own candump reader and writer) against the
//! socketcan crate's `dump` module as an independent peer: every line one
//! writes the other reads to the same frame, and back.
//!
//! Why the rig keeps its own: `sim`, `report` and `console` build on any
//! host (the in-process rig needs no Linux), and the socketcan crate builds
//! only where Linux's CAN headers are. The rig's reader also refuses, with
//! a reason, what this bus never carries (remote and FD frames), where the
//! socketcan reader accepts them: both are shown here.
use embedded_can::{Frame, Id};
use hev_sim::candump::{format_line, parse_line};
use socketcan::CanAnyFrame;
use socketcan::dump::Reader;

/// What the peer read: time (µs), interface, ID, extended, data, a data frame.
type Read = (u64, String, u32, bool, Vec<u8>, bool);

fn peer_read(line: &str) -> Result<Read, String> {
    let text = format!("{line}\n");
    let mut r = Reader::from_reader(text.as_bytes());
    let rec = r.next_record().map_err(|e| format!("{e:?}"))?.ok_or("no record")?;
    let (id, data, data_frame) = match &rec.frame {
        CanAnyFrame::Normal(f) => (f.id(), f.data().to_vec(), true),
        CanAnyFrame::Remote(f) => (f.id(), Vec::new(), false),
        CanAnyFrame::Fd(f) => (f.id(), f.data().to_vec(), false),
        CanAnyFrame::Error(_) => return Err("error frame".into()),
    };
    let (raw, ext) = match id {
        Id::Standard(s) => (s.as_raw() as u32, false),
        Id::Extended(e) => (e.as_raw(), true),
    };
    Ok((rec.t_us, rec.device, raw, ext, data, data_frame))
}

#[test]
fn lines_the_rig_writes_the_peer_reads_the_same() {
    let cases: [(u64, &str, u32, bool, &[u8]); 6] = [
        (1_765_000_000_000_000, "vcan0", 0x300, false, &[0x1A, 0x00, 0x80, 0x0C, 0, 0, 0, 0]),
        (1_765_000_000_000_001, "can0", 0x100, false, &[]),
        (1, "vcan0", 0x7FF, false, &[0xFF]),
        (1_700_000_000_123_456, "slcan0", 0x1FFF_FFFF, true, &[1, 2, 3, 4, 5, 6, 7, 8]),
        (42_000_001, "vcan0", 0x000, false, &[0, 0]),
        (18_446_744_073_709, "vcan0", 0x0000_0123, true, &[0xAB; 5]),
    ];
    for (t, dev, id, ext, data) in cases {
        let line = format_line(t, dev, id, ext, data);
        let peer = peer_read(&line).unwrap_or_else(|e| panic!("{line}: the peer refused it: {e}"));
        assert_eq!(peer, (t, dev.to_string(), id, ext, data.to_vec(), true), "{line}");
        let ours = parse_line(&line).unwrap();
        assert_eq!(
            (ours.time_us, ours.channel, ours.id, ours.extended, ours.data),
            (t, dev.into(), id, ext, data.to_vec())
        );
    }
}

#[test]
fn lines_the_peer_writes_the_rig_reads_the_same() {
    // candump -L's own spellings, as can-utils and the peer write them
    for line in [
        "(1765000000.000000) vcan0 123#DEADBEEF",
        "(0000000001.500000) can0 7FF#",
        "(1765000000.999999) vcan0 12345678#0011223344556677",
        "(1765000000.000010) vcan0 200#9300000000001000 R",
        "(1765000000.000010) vcan0 200#9300000000001000 T",
    ] {
        let (t, dev, id, ext, data, _) = peer_read(line).unwrap();
        let ours = parse_line(line).unwrap_or_else(|e| panic!("{line}: {e}"));
        assert_eq!((ours.time_us, ours.channel, ours.id, ours.extended, ours.data), (t, dev, id, ext, data), "{line}");
    }
}

#[test]
fn frames_this_bus_never_carries_the_rig_refuses_with_a_reason() {
    for (line, why) in [("(1.000000) vcan0 123#R", "remote frames"), ("(1.000000) vcan0 123##1112233", "CAN FD")] {
        assert!(peer_read(line).is_ok(), "the peer reads {line}");
        let e = parse_line(line).unwrap_err().to_string();
        assert!(e.contains(why), "{line}: {e}");
    }
    // and both refuse what is no candump line
    for line in ["(1.0) vcan0 123#00", "vcan0 123#00", "(1.000000) vcan0 123#0"] {
        assert!(peer_read(line).is_err() && parse_line(line).is_err(), "{line}");
    }
}
