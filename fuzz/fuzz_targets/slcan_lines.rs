//! The SLCAN link's receiver (protocol::slcan, the firmware's CAN
//! controller) on arbitrary bytes, as garbage on a UART gives them: it
//! never panics, holds at most one line, and every frame it accepts writes
//! back as a line that reads as the same frame.
#![no_main]

use hev_protocol::slcan::{self, Line, LineDecoder, MAX_LINE};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    let mut d = LineDecoder::new();
    for b in bytes {
        if let Some(Line::Frame(f)) = d.push(*b) {
            let mut out = [0u8; MAX_LINE];
            let n = slcan::encode(&f, &mut out);
            assert_eq!(out[n - 1], b'\r');
            assert_eq!(slcan::parse(&out[..n - 1]), Some(Line::Frame(f)));
        }
        assert!(d.pending() <= MAX_LINE);
    }
});
