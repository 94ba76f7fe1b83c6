//! Any text through the candump line parser (`hev decode`, traces): an
//! error or a frame, never a panic; a frame it accepts formats back to a
//! line that parses to the same frame.
#![no_main]
use hev_sim::candump::{format_line, parse_line};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|line: &str| {
    if let Ok(f) = parse_line(line) {
        let again = format_line(f.time_us, &f.channel, f.id, f.extended, &f.data);
        assert_eq!(parse_line(&again).as_ref(), Ok(&f), "{again}");
    }
});
