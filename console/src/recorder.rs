//! Traces the console writes in candump format: the whole bus while
//! recording (`r`), and the driver frames it sends (`--record-inputs`).
//! Each line is stamped with the wall clock, later than the last by at
//! least 1 µs, and names the trace's channel (where `canplayer` replays it).
use std::fs::File;
use std::io::{BufWriter, Write};

use hev_sim::candump;
use hev_sim::closed_loop::epoch_now_us;

pub(crate) struct Recorder {
    /// The whole bus, and the file's name.
    bus: Option<(BufWriter<File>, String)>,
    inputs: Option<BufWriter<File>>,
    channel: String,
    last_stamp_us: u64,
}

impl Recorder {
    pub(crate) fn new(inputs: Option<File>, channel: String) -> Self {
        Recorder { bus: None, inputs: inputs.map(BufWriter::new), channel, last_stamp_us: 0 }
    }

    pub(crate) fn set_channel(&mut self, channel: &str) {
        self.channel = channel.to_string();
    }

    /// Whether the whole bus is being recorded.
    pub(crate) fn recording(&self) -> bool {
        self.bus.is_some()
    }

    /// A frame on the bus; `sent` if the console sent it.
    pub(crate) fn frame(&mut self, id: u16, data: &[u8], sent: bool) {
        let stamp = epoch_now_us().max(self.last_stamp_us + 1);
        self.last_stamp_us = stamp;
        let line = candump::format_line(stamp, &self.channel, id as u32, false, data);
        if let Some((w, _)) = self.bus.as_mut() {
            let _ = writeln!(w, "{line}");
        }
        if sent && let Some(w) = self.inputs.as_mut() {
            let _ = writeln!(w, "{line}");
        }
    }

    /// Starts or stops the bus trace (`console-<epoch s>.log` in the
    /// working directory); returns what to tell the user.
    pub(crate) fn toggle(&mut self) -> String {
        if let Some((mut w, name)) = self.bus.take() {
            let _ = w.flush();
            return format!("trace saved: {name}");
        }
        let name = format!("console-{}.log", epoch_now_us() / 1_000_000);
        match File::create(&name) {
            Ok(f) => {
                self.bus = Some((BufWriter::new(f), name.clone()));
                format!("recording to {name}")
            }
            Err(e) => format!("cannot record: {e}"),
        }
    }

    /// Writes out what the traces hold.
    pub(crate) fn flush(&mut self) {
        if let Some((w, _)) = self.bus.as_mut() {
            let _ = w.flush();
        }
        if let Some(w) = self.inputs.as_mut() {
            let _ = w.flush();
        }
    }
}
