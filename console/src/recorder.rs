//! Traces the console writes in candump format: the whole bus while
//! recording (`r`), and the driver frames it sends (`--record-inputs`).
//! Each line is stamped with the wall clock, later than the last by at
//! least 1 µs, and names the trace's channel (where `canplayer` replays it).
use std::fs::File;
use std::io::BufWriter;

use hev_sim::candump::Capture;
use hev_sim::closed_loop::epoch_now_us;

pub(crate) struct Recorder {
    /// The whole bus, and the file's name.
    bus: Option<(Capture<BufWriter<File>>, String)>,
    inputs: Option<Capture<BufWriter<File>>>,
    channel: String,
}

impl Recorder {
    pub(crate) fn new(inputs: Option<File>, channel: String) -> Self {
        Recorder { bus: None, inputs: inputs.map(|f| Capture::new(BufWriter::new(f), &channel)), channel }
    }

    pub(crate) fn set_channel(&mut self, channel: &str) {
        self.channel = channel.to_string();
        if let Some(c) = self.inputs.as_mut() {
            c.set_channel(channel);
        }
        if let Some((c, _)) = self.bus.as_mut() {
            c.set_channel(channel);
        }
    }

    /// Whether the whole bus is being recorded.
    pub(crate) fn recording(&self) -> bool {
        self.bus.is_some()
    }

    /// A frame on the bus; `sent` if the console sent it.
    pub(crate) fn frame(&mut self, id: u16, data: &[u8], sent: bool) {
        let now = epoch_now_us();
        if let Some((c, _)) = self.bus.as_mut() {
            let _ = c.frame(now, id as u32, false, data);
        }
        if sent && let Some(c) = self.inputs.as_mut() {
            let _ = c.frame(now, id as u32, false, data);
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
                self.bus = Some((Capture::new(BufWriter::new(f), &self.channel), name.clone()));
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
