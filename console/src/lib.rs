//! `hev console`: drive and watch the car live from a terminal. It is the
//! DRIVER node (throttle, mode request, the paper's sliders in MANUAL,
//! grade and wind) and shows the bus decoded with the DBC: the plant's
//! signals, the ECU's mode, faults and DTCs, E2E and timeout errors, and
//! rolling charts; or (key `b`) a bus monitor: every ID with its count,
//! rate, period, jitter and last payload (the bytes that changed in the
//! last second highlighted), filtered by sending node (`n`), frozen with `p`. On SocketCAN, or on the in-process rig it starts.
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::io::Write;
use std::time::{Duration, Instant};

use hev_plant::VehicleParams;
use hev_protocol::Message;
use hev_protocol::e2e::E2eReceiver;
use hev_protocol::messages::*;
use ratatui::crossterm::event::{self, Event, KeyCode, KeyEventKind};
use ratatui::layout::{Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols;
use ratatui::text::{Line, Span};
use ratatui::widgets::{Axis, Block, Borders, Cell, Chart, Dataset, GraphType, Paragraph, Row, Table};

use embedded_can::{Frame, nb::Can};
use hev_sim::SimError;
use hev_sim::bus::{BusFrame, Port};
use hev_sim::candump;
use hev_sim::closed_loop::Rig;
pub use hev_sim::driver_node::DriverInputs;
use hev_sim::driver_node::DriverNode;

/// The ECU core and the plant in this process, paced on the wall clock:
/// the console's end of the rig's bus. Receiving catches the rig up with
/// the wall clock (at most 1 s at once).
pub struct InProcessBus {
    rig: Rig,
    port: Port,
    start: Instant,
}

impl InProcessBus {
    /// Starts the rig (car at rest, engine at idle).
    pub fn new(params: &VehicleParams, initial_soc_pct: f64) -> Result<Self, SimError> {
        let rig = Rig::new(params, initial_soc_pct)?;
        let port = rig.port();
        Ok(InProcessBus { rig, port, start: Instant::now() })
    }
}

impl Can for InProcessBus {
    type Frame = BusFrame;
    type Error = SimError;

    fn transmit(&mut self, frame: &BusFrame) -> nb::Result<Option<BusFrame>, SimError> {
        // the rig's queues are sized for a tick; an overrun loses a frame for
        // that node, as on a bus
        let _ = self.port.transmit(frame);
        Ok(None)
    }

    fn receive(&mut self) -> nb::Result<BusFrame, SimError> {
        let now_ms = self.start.elapsed().as_millis() as u64;
        for _ in 0..100 {
            if let Ok(f) = self.port.receive() {
                return Ok(f);
            }
            if self.rig.time_ms() + 10 > now_ms {
                break;
            }
            self.rig.tick(None).map_err(nb::Error::Other)?;
        }
        self.port.receive().map_err(|_| nb::Error::WouldBlock)
    }
}

/// What stops the console.
#[derive(Debug, thiserror::Error)]
pub enum ConsoleError {
    /// The bus failed.
    #[error("bus {0}")]
    Bus(String),
    /// The terminal failed.
    #[error("terminal: {0}")]
    Terminal(#[from] std::io::Error),
}

const MODES: [(&str, DriverCommandModeRequest); 5] = [
    ("AUTO", DriverCommandModeRequest::Auto),
    ("CHARGING", DriverCommandModeRequest::Charging),
    ("ICE_ONLY", DriverCommandModeRequest::IceOnly),
    ("SYNERGY", DriverCommandModeRequest::Synergy),
    ("MANUAL", DriverCommandModeRequest::Manual),
];

/// The bus monitor's window for rates, periods and jitter.
const MONITOR_WINDOW: Duration = Duration::from_secs(2);

/// Nodes the bus monitor filters by (`n` steps through them).
const NODE_FILTERS: [&str; 4] = ["all", "DRIVER", "ECU", "PLANT"];

/// One CAN ID's traffic as the bus monitor shows it.
#[derive(Clone, Debug, Default)]
struct Traffic {
    count: u64,
    recent: VecDeque<Instant>,
    last_data: Vec<u8>,
    /// When each byte last changed.
    changed_at: [Option<Instant>; 8],
}

/// A byte that changed this recently is highlighted in the bus monitor.
const CHANGED_FOR: Duration = Duration::from_secs(1);

/// A row of the bus monitor, as drawn (kept while paused).
#[derive(Clone, Debug, PartialEq)]
pub struct MonitorRow {
    /// CAN ID.
    pub id: u16,
    /// The DBC's name, or "?" for an ID it does not define.
    pub name: &'static str,
    /// Sending node (the DBC's transmitter).
    pub sender: &'static str,
    /// Frames since the console started.
    pub count: u64,
    /// Frames per second over the last 2 s.
    pub rate_hz: f64,
    /// Mean period over the last 2 s, ms.
    pub period_ms: f64,
    /// Standard deviation of the period over the last 2 s, ms.
    pub jitter_ms: f64,
    /// The last payload, hex.
    pub data: String,
    /// Which of its bytes changed in the last second.
    pub changed: Vec<bool>,
}

struct Seen {
    last: Instant,
    msg: Message,
    e2e: E2eReceiver,
    e2e_errors: u64,
    range_errors: u64,
}

/// The console's state.
pub struct Console<B: Can> {
    bus: B,
    name: String,
    /// The driver's inputs.
    pub inputs: DriverInputs,
    driver: DriverNode,
    seen: HashMap<u16, Seen>,
    unknown: u64,
    /// Receive overruns the bus reported (frames lost before they were read).
    overruns: u64,
    last_rx: Option<Instant>,
    history: VecDeque<(f64, f64, f64, f64, f64)>,
    start: Instant,
    last_hist: Instant,
    recording: Option<(std::io::BufWriter<std::fs::File>, String)>,
    record_inputs: Option<std::io::BufWriter<std::fs::File>>,
    status: String,
    /// The interface named on the traces' lines.
    trace_channel: String,
    /// The last trace stamp: each line's is later by at least 1 µs.
    last_stamp_us: u64,
    traffic: BTreeMap<u16, Traffic>,
    /// The bus monitor in place of the charts.
    pub monitor: bool,
    /// The bus monitor frozen: the rows when `p` was pressed.
    paused: Option<Vec<MonitorRow>>,
    node_filter: usize,
}

use hev_sim::closed_loop::epoch_now_us as epoch_us;

impl<B: Can> Console<B>
where
    B::Error: std::fmt::Debug,
{
    /// A console on a bus named `name`; `record_inputs` receives the driver
    /// frames it sends.
    pub fn new(bus: B, name: &str, record_inputs: Option<std::fs::File>) -> Self {
        let now = Instant::now();
        Console {
            bus,
            name: name.to_string(),
            inputs: DriverInputs::default(),
            driver: DriverNode::new(),
            seen: HashMap::new(),
            unknown: 0,
            overruns: 0,
            last_rx: None,
            history: VecDeque::new(),
            start: now,
            last_hist: now,
            recording: None,
            record_inputs: record_inputs.map(std::io::BufWriter::new),
            status: String::new(),
            trace_channel: name.replace(' ', "-"),
            last_stamp_us: 0,
            traffic: BTreeMap::new(),
            monitor: false,
            paused: None,
            node_filter: 0,
        }
    }

    /// The interface its traces name on every line (default: the bus's
    /// name), so that `canplayer` replays them with no mapping.
    pub fn with_trace_channel(mut self, channel: &str) -> Self {
        self.trace_channel = channel.to_string();
        self
    }

    fn log_frame(&mut self, id: u16, data: &[u8], sent: bool) {
        let stamp = epoch_us().max(self.last_stamp_us + 1);
        self.last_stamp_us = stamp;
        let line = candump::format_line(stamp, &self.trace_channel, id as u32, false, data);
        if let Some((w, _)) = self.recording.as_mut() {
            let _ = writeln!(w, "{line}");
        }
        if sent && let Some(w) = self.record_inputs.as_mut() {
            let _ = writeln!(w, "{line}");
        }
    }

    /// Starts or stops a candump-format trace of everything on the bus.
    pub fn toggle_recording(&mut self) {
        if let Some((mut w, name)) = self.recording.take() {
            let _ = w.flush();
            self.status = format!("trace saved: {name}");
            return;
        }
        let name = format!("console-{}.log", epoch_us() / 1_000_000);
        match std::fs::File::create(&name) {
            Ok(f) => {
                self.status = format!("recording to {name}");
                self.recording = Some((std::io::BufWriter::new(f), name));
            }
            Err(e) => self.status = format!("cannot record: {e}"),
        }
    }

    fn send_due(&mut self) -> Result<(), ConsoleError> {
        let now_ms = self.start.elapsed().as_millis() as u64;
        for m in self.driver.frames_due(now_ms, &self.inputs) {
            if let Some(f) = hev_protocol::to_frame::<B::Frame>(&m) {
                nb::block!(self.bus.transmit(&f)).map_err(|e| ConsoleError::Bus(format!("{}: {e:?}", self.name)))?;
            }
            self.log_frame(m.spec().id, m.as_bytes(), true);
        }
        Ok(())
    }

    /// Frames that arrived since the last call: 11-bit data frames' ID and data.
    fn poll(&mut self) -> Result<Vec<(u16, Vec<u8>)>, ConsoleError> {
        let mut out = Vec::new();
        for _ in 0..4096 {
            match self.bus.receive() {
                Ok(f) => {
                    if let embedded_can::Id::Standard(id) = f.id()
                        && !f.is_remote_frame()
                    {
                        out.push((id.as_raw(), f.data().to_vec()));
                    }
                }
                Err(nb::Error::WouldBlock) => break,
                Err(nb::Error::Other(e)) if embedded_can::Error::kind(&e) == embedded_can::ErrorKind::Overrun => {
                    self.overruns += 1;
                }
                Err(nb::Error::Other(e)) => return Err(ConsoleError::Bus(format!("{}: {e:?}", self.name))),
            }
        }
        Ok(out)
    }

    /// Sends what is due, takes what arrived.
    pub fn pump(&mut self) -> Result<(), ConsoleError> {
        self.send_due()?;
        let now = Instant::now();
        for (id, data) in self.poll()? {
            self.last_rx = Some(now);
            self.log_frame(id, &data, false);
            let t = self.traffic.entry(id).or_default();
            t.count += 1;
            t.recent.push_back(now);
            while t.recent.front().is_some_and(|x| now.duration_since(*x) > MONITOR_WINDOW) {
                t.recent.pop_front();
            }
            for (k, b) in data.iter().enumerate().take(8) {
                if t.last_data.get(k) != Some(b) && t.count > 1 {
                    t.changed_at[k] = Some(now);
                }
            }
            t.last_data.clone_from(&data);
            let Ok(msg) = Message::decode_standard(id, &data) else {
                self.unknown += 1;
                continue;
            };
            let spec = msg.spec();
            let seen = self.seen.entry(id).or_insert_with(|| Seen {
                last: now,
                msg,
                e2e: E2eReceiver::new(3),
                e2e_errors: 0,
                range_errors: 0,
            });
            if let Some(cfg) = spec.e2e
                && seen.e2e.check(cfg.data_id, msg.as_bytes()).is_err()
            {
                seen.e2e_errors += 1;
                continue;
            }
            if spec.check_ranges(msg.as_bytes()).is_err() {
                seen.range_errors += 1;
            }
            seen.last = now;
            seen.msg = msg;
        }
        if now.duration_since(self.last_hist) >= Duration::from_millis(100) {
            self.last_hist = now;
            let t = now.duration_since(self.start).as_secs_f64();
            let get = |c: &Self, id: u16, sig: &str| c.value(id, sig).unwrap_or(f64::NAN);
            let point = (
                t,
                get(self, PlantEngine::ID, "EngineSpeed"),
                get(self, PlantMotorGenerator::ID, "MgSpeed"),
                get(self, PlantVehicle::ID, "VehicleSpeed"),
                get(self, PlantBattery::ID, "BatterySoc"),
            );
            self.history.push_back(point);
            while self.history.front().is_some_and(|p| t - p.0 > 60.0) {
                self.history.pop_front();
            }
        }
        Ok(())
    }

    /// A message is stale when three of its cycles passed without a good frame.
    fn fresh(&self, id: u16) -> Option<&Seen> {
        let s = self.seen.get(&id)?;
        let cycle = s.msg.spec().cycle_time_ms.max(10) as u64;
        (s.last.elapsed() <= Duration::from_millis(3 * cycle + 50)).then_some(s)
    }

    /// A signal's physical value, if its message is fresh.
    pub fn value(&self, id: u16, signal: &str) -> Option<f64> {
        let s = self.fresh(id)?;
        let sig = s.msg.spec().signal(signal)?;
        Some(sig.get_physical(s.msg.as_bytes()))
    }

    fn choice(&self, id: u16, signal: &str) -> Option<&'static str> {
        let s = self.fresh(id)?;
        let sig = s.msg.spec().signal(signal)?;
        sig.choice(sig.get_raw(s.msg.as_bytes()))
    }

    /// Whether nothing arrived for half a second.
    pub fn silent(&self) -> bool {
        self.last_rx.is_none_or(|t| t.elapsed() > Duration::from_millis(500))
    }

    /// Applies a key; false to quit.
    pub fn key(&mut self, code: KeyCode) -> bool {
        let i = &mut self.inputs;
        match code {
            KeyCode::Char('q') | KeyCode::Esc => return false,
            KeyCode::Up => i.throttle_pct = (i.throttle_pct + 5.0).min(100.0),
            KeyCode::Down => i.throttle_pct = (i.throttle_pct - 5.0).max(0.0),
            KeyCode::Char('a') => i.request = DriverCommandModeRequest::Auto,
            KeyCode::Char('c') => i.request = DriverCommandModeRequest::Charging,
            KeyCode::Char('i') => i.request = DriverCommandModeRequest::IceOnly,
            KeyCode::Char('s') => i.request = DriverCommandModeRequest::Synergy,
            KeyCode::Char('m') => i.request = DriverCommandModeRequest::Manual,
            KeyCode::Char('k') => i.key_on = !i.key_on,
            KeyCode::Char('[') => i.sun_band_force_n = (i.sun_band_force_n - 250.0).max(0.0),
            KeyCode::Char(']') => i.sun_band_force_n = (i.sun_band_force_n + 250.0).min(8000.0),
            KeyCode::Char('{') => i.ring_band_force_n = (i.ring_band_force_n - 250.0).max(0.0),
            KeyCode::Char('}') => i.ring_band_force_n = (i.ring_band_force_n + 250.0).min(8000.0),
            KeyCode::Char('g') => {
                i.mg_switch = match i.mg_switch {
                    DriverCommandManualMgSwitch::Grounded => DriverCommandManualMgSwitch::Forward,
                    DriverCommandManualMgSwitch::Forward => DriverCommandManualMgSwitch::Reverse,
                    _ => DriverCommandManualMgSwitch::Grounded,
                }
            }
            KeyCode::Left => i.grade_pct = (i.grade_pct - 1.0).max(-30.0),
            KeyCode::Right => i.grade_pct = (i.grade_pct + 1.0).min(30.0),
            KeyCode::Char('w') => i.wind_speed_mps = (i.wind_speed_mps - 1.0).max(-50.0),
            KeyCode::Char('W') => i.wind_speed_mps = (i.wind_speed_mps + 1.0).min(50.0),
            KeyCode::Char('r') => self.toggle_recording(),
            KeyCode::Char('b') => self.monitor = !self.monitor,
            KeyCode::Char('p') => {
                self.paused = if self.paused.is_some() { None } else { Some(self.monitor_rows()) };
            }
            KeyCode::Char('n') => self.node_filter = (self.node_filter + 1) % NODE_FILTERS.len(),
            _ => {}
        }
        true
    }

    /// The bus monitor's rows now: every ID seen (of the filtered node),
    /// with its count, and its rate, period and jitter over the last 2 s.
    pub fn monitor_rows(&self) -> Vec<MonitorRow> {
        let now = Instant::now();
        let filter = NODE_FILTERS[self.node_filter];
        self.traffic
            .iter()
            .filter_map(|(id, t)| {
                let spec = Message::decode_standard(*id, &t.last_data).ok().map(|m| m.spec());
                let (name, sender) = spec.map_or(("?", "?"), |s| (s.name, s.transmitter));
                if filter != "all" && sender != filter {
                    return None;
                }
                let recent: Vec<&Instant> =
                    t.recent.iter().filter(|x| now.duration_since(**x) <= MONITOR_WINDOW).collect();
                let gaps: Vec<f64> =
                    recent.windows(2).map(|w| w[1].duration_since(*w[0]).as_secs_f64() * 1000.0).collect();
                let (period_ms, jitter_ms) = hev_sim::mean_and_sd(&gaps);
                let data = t.last_data.iter().map(|b| format!("{b:02X}")).collect::<String>();
                let changed = (0..t.last_data.len().min(8))
                    .map(|k| t.changed_at[k].is_some_and(|c| now.duration_since(c) <= CHANGED_FOR))
                    .collect();
                Some(MonitorRow {
                    id: *id,
                    name,
                    sender,
                    count: t.count,
                    rate_hz: recent.len() as f64 / MONITOR_WINDOW.as_secs_f64(),
                    period_ms,
                    jitter_ms,
                    data,
                    changed,
                })
            })
            .collect()
    }

    fn draw_monitor(&self, f: &mut ratatui::Frame, area: Rect) {
        let rows = self.paused.clone().unwrap_or_else(|| self.monitor_rows());
        let title = format!(
            "Bus monitor: {} IDs, node {}{}  (b charts  n node  p pause)",
            rows.len(),
            NODE_FILTERS[self.node_filter],
            if self.paused.is_some() { "  PAUSED" } else { "" }
        );
        let table = Table::new(
            rows.iter().map(|r| {
                Row::new(vec![
                    Cell::from(format!("{:03X}", r.id)),
                    Cell::from(r.name.split_once('_').map_or(r.name, |x| x.1)),
                    Cell::from(format!("{:>7}", r.count)),
                    Cell::from(format!("{:>5.0}", r.rate_hz)),
                    Cell::from(format!("{:>6.1}", r.period_ms)),
                    Cell::from(format!("{:>5.2}", r.jitter_ms)),
                    Cell::from(Line::from(
                        (0..r.data.len() / 2)
                            .map(|k| {
                                let byte = r.data[2 * k..2 * k + 2].to_string();
                                if r.changed.get(k) == Some(&true) {
                                    Span::styled(byte, Style::default().fg(Color::Black).bg(Color::Yellow))
                                } else {
                                    Span::raw(byte)
                                }
                            })
                            .collect::<Vec<_>>(),
                    )),
                ])
            }),
            [
                Constraint::Length(3),
                Constraint::Length(15),
                Constraint::Length(7),
                Constraint::Length(5),
                Constraint::Length(6),
                Constraint::Length(5),
                Constraint::Min(16),
            ],
        )
        .header(
            Row::new(vec!["ID", "message", "count", "Hz", "ms", "σ ms", "data"])
                .style(Style::default().add_modifier(Modifier::BOLD)),
        )
        .block(Block::default().borders(Borders::ALL).title(title));
        f.render_widget(table, area);
    }

    fn fmt(&self, id: u16, sig: &str, digits: usize, unit: &str) -> String {
        match self.value(id, sig) {
            Some(v) => format!("{v:>8.digits$} {unit}"),
            None => format!("{:>8} {unit}", "--"),
        }
    }

    /// Draws one frame of the screen.
    pub fn draw(&self, f: &mut ratatui::Frame) {
        let rows = Layout::default()
            .direction(Direction::Vertical)
            .constraints([Constraint::Length(1), Constraint::Length(12), Constraint::Min(6), Constraint::Length(2)])
            .split(f.area());
        f.render_widget(Paragraph::new(self.title_line()), rows[0]);
        let cols = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([Constraint::Percentage(50), Constraint::Percentage(50)])
            .split(rows[1]);
        f.render_widget(
            Paragraph::new(self.driver_ecu_lines()).block(Block::default().borders(Borders::ALL).title("Driver / ECU")),
            cols[0],
        );
        f.render_widget(
            Paragraph::new(self.car_lines()).block(Block::default().borders(Borders::ALL).title("Car")),
            cols[1],
        );
        // rolling charts, or the bus monitor
        if self.monitor {
            self.draw_monitor(f, rows[2]);
        } else {
            self.draw_charts(f, rows[2]);
        }
        f.render_widget(
            Paragraph::new(vec![
                Line::from("Up/Down throttle  a/c/i/s/m AUTO/CHARGING/ICE/SYNERGY/MANUAL  k key  b bus"),
                Line::from("[ ] sun  { } ring band  g MG  Left/Right grade  w/W wind  r rec  q quit"),
            ]),
            rows[3],
        );
    }

    /// The title bar: the bus, LIVE or BUS SILENT, REC.
    fn title_line(&self) -> Line<'static> {
        let live = if self.silent() {
            Span::styled(" BUS SILENT ", Style::default().fg(Color::White).bg(Color::Red).add_modifier(Modifier::BOLD))
        } else {
            Span::styled(" LIVE ", Style::default().fg(Color::Black).bg(Color::Green))
        };
        let rec = if self.recording.is_some() {
            Span::styled(" REC ", Style::default().bg(Color::Red))
        } else {
            Span::raw("")
        };
        Line::from(vec![Span::raw(format!("hev console on {} ", self.name)), live, Span::raw(" "), rec])
    }

    /// The fault bits set in the latest fresh ECU_Status.
    fn active_faults(&self) -> Vec<&'static str> {
        let Some(s) = self.fresh(EcuStatus::ID) else { return Vec::new() };
        s.msg
            .spec()
            .signals
            .iter()
            .filter(|x| x.name.starts_with("Fault") && x.get_raw(s.msg.as_bytes()) != 0)
            .map(|x| x.name.trim_start_matches("Fault"))
            .collect()
    }

    /// Messages that timed out, by CAN ID, without the node prefix (the
    /// first ones fit the box).
    fn stale_messages(&self) -> Vec<&'static str> {
        let mut stale: Vec<(u16, &'static str)> = self
            .seen
            .iter()
            .filter(|(id, _)| self.fresh(**id).is_none())
            .map(|(id, s)| {
                let n = s.msg.spec().name;
                (*id, n.split_once('_').map(|x| x.1).unwrap_or(n))
            })
            .collect();
        stale.sort_unstable();
        stale.into_iter().map(|x| x.1).collect()
    }

    /// The left panel: the driver's inputs, the ECU's mode, commands and faults.
    fn driver_ecu_lines(&self) -> Vec<Line<'static>> {
        let i = &self.inputs;
        let req = MODES.iter().find(|(_, m)| *m == i.request).map(|(n, _)| *n).unwrap_or("?");
        let mode =
            self.choice(EcuStatus::ID, "ActiveMode").or_else(|| self.choice(EcuActuatorCommand::ID, "CmdActiveMode"));
        let faults = self.active_faults();
        let e2e: u64 = self.seen.values().map(|s| s.e2e_errors).sum();
        let stale = self.stale_messages();
        let mg = match i.mg_switch {
            DriverCommandManualMgSwitch::Forward => "FORWARD",
            DriverCommandManualMgSwitch::Reverse => "REVERSE",
            _ => "GROUNDED",
        };
        vec![
            Line::from(format!("Throttle {:>5.1} %   Request {req}", i.throttle_pct)),
            Line::from(format!(
                "Key {}   Grade {:+.0} %  Wind {:+.0} m/s",
                if i.key_on { "ON" } else { "OFF" },
                i.grade_pct,
                i.wind_speed_mps
            )),
            Line::from(format!("Man: sun {:>4.0} ring {:>4.0} N MG {mg}", i.sun_band_force_n, i.ring_band_force_n)),
            Line::from(vec![
                Span::raw("ECU mode "),
                Span::styled(
                    mode.unwrap_or("--").to_string(),
                    Style::default().add_modifier(Modifier::BOLD).fg(Color::Yellow),
                ),
                Span::raw(format!(
                    "  MIL {}",
                    if self.value(EcuStatus::ID, "MilOn") == Some(1.0) { "ON" } else { "off" }
                )),
            ]),
            Line::from(format!(
                "Cmd: sun{} ring{}",
                self.fmt(EcuActuatorCommand::ID, "SunBandForceCmd", 0, "N"),
                self.fmt(EcuActuatorCommand::ID, "RingBandForceCmd", 0, "N")
            )),
            Line::from(format!(
                "Cmd: MG {}  thr{}",
                self.choice(EcuActuatorCommand::ID, "MgSwitchCmd").unwrap_or("--"),
                self.fmt(EcuActuatorCommand::ID, "EngineThrottleCmd", 1, "%")
            )),
            Line::from(format!(
                "DTCs {}  Faults {}",
                self.value(EcuStatus::ID, "DtcCount").map(|v| format!("{v:.0}")).unwrap_or("--".into()),
                if faults.is_empty() { "none".to_string() } else { faults.join(",") }
            )),
            Line::from(format!("E2E errors {e2e}  unknown IDs {}  overruns {}", self.unknown, self.overruns)),
            Line::from(if stale.is_empty() {
                "Timed out: none".to_string()
            } else {
                format!("Timed out ({}): {}", stale.len(), stale.join(","))
            }),
            Line::from(self.status.clone()),
        ]
    }

    /// The right panel: the plant's signals.
    fn car_lines(&self) -> Vec<Line<'static>> {
        vec![
            Line::from(format!("Engine  {}", self.fmt(PlantEngine::ID, "EngineSpeed", 0, "rpm"))),
            Line::from(format!("MG      {}", self.fmt(PlantMotorGenerator::ID, "MgSpeed", 0, "rpm"))),
            Line::from(format!("Sun     {}", self.fmt(PlantPsd::ID, "SunSpeed", 0, "rpm"))),
            Line::from(format!("Carrier {}", self.fmt(PlantPsd::ID, "CarrierSpeed", 0, "rpm"))),
            Line::from(format!("Ring    {}", self.fmt(PlantPsd::ID, "RingSpeed", 0, "rpm"))),
            Line::from(format!("Vehicle {}", self.fmt(PlantVehicle::ID, "VehicleSpeed", 1, "km/h"))),
            Line::from(format!("SOC     {}", self.fmt(PlantBattery::ID, "BatterySoc", 2, "%"))),
            Line::from(format!(
                "Battery{}{}",
                self.fmt(PlantBattery::ID, "BatteryVoltage", 1, "V"),
                self.fmt(PlantBattery::ID, "BatteryCurrent", 1, "A")
            )),
            Line::from(format!("Fuel    {}", self.fmt(PlantEnergy::ID, "FuelRate", 2, "g/s"))),
            Line::from(format!(
                "Bands  {}{}",
                self.fmt(PlantBrakes::ID, "SunBandForce", 0, "N"),
                self.fmt(PlantBrakes::ID, "RingBandForce", 0, "N")
            )),
        ]
    }

    fn draw_charts(&self, f: &mut ratatui::Frame, area: Rect) {
        let cols = Layout::default()
            .direction(Direction::Horizontal)
            .constraints([Constraint::Percentage(60), Constraint::Percentage(40)])
            .split(area);
        let t1 = self.history.back().map(|p| p.0).unwrap_or(0.0);
        let t0 = (t1 - 60.0).max(0.0);
        let pick = |f: fn(&(f64, f64, f64, f64, f64)) -> f64| -> Vec<(f64, f64)> {
            self.history.iter().filter(|p| f(p).is_finite()).map(|p| (p.0, f(p))).collect()
        };
        let (eng, mg, veh, soc) = (pick(|p| p.1), pick(|p| p.2), pick(|p| p.3 * 20.0), pick(|p| p.4));
        let speeds = [
            Dataset::default()
                .name("engine")
                .marker(symbols::Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(Color::Cyan))
                .data(&eng),
            Dataset::default()
                .name("MG")
                .marker(symbols::Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(Color::Red))
                .data(&mg),
            Dataset::default()
                .name("km/h x20")
                .marker(symbols::Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::default().fg(Color::Green))
                .data(&veh),
        ];
        let (lo, hi) =
            eng.iter().chain(&mg).chain(&veh).fold((0.0f64, 1000.0f64), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let time_axis = || {
            Axis::default()
                .bounds([t0, t1.max(t0 + 1.0)])
                .labels([format!("{t0:.0} s"), format!("{:.0} s", t1.max(t0 + 1.0))])
        };
        // the legend always shown, whatever the terminal's size
        let always = (Constraint::Ratio(1, 1), Constraint::Ratio(1, 1));
        f.render_widget(
            Chart::new(speeds.to_vec())
                .block(Block::default().borders(Borders::ALL).title("speeds, rpm (last 60 s)"))
                .x_axis(time_axis())
                .y_axis(Axis::default().bounds([lo, hi]).labels([format!("{lo:.0}"), format!("{hi:.0}")]))
                .hidden_legend_constraints(always),
            cols[0],
        );
        let (slo, shi) = soc.iter().fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.1), b.max(p.1)));
        let (slo, shi) = if slo <= shi { (slo - 0.5, shi + 0.5) } else { (0.0, 100.0) };
        f.render_widget(
            Chart::new(vec![
                Dataset::default()
                    .name("SOC")
                    .marker(symbols::Marker::Braille)
                    .graph_type(GraphType::Line)
                    .style(Style::default().fg(Color::Magenta))
                    .data(&soc),
            ])
            .block(Block::default().borders(Borders::ALL).title("SOC, %"))
            .x_axis(time_axis())
            .y_axis(Axis::default().bounds([slo, shi]).labels([format!("{slo:.1}"), format!("{shi:.1}")]))
            .hidden_legend_constraints(always),
            cols[1],
        );
    }
}

/// Runs the console until `q`; restores the terminal in every case.
pub fn run<B: Can>(mut console: Console<B>) -> Result<(), ConsoleError>
where
    B::Error: std::fmt::Debug,
{
    let mut terminal = ratatui::init();
    let result = (|| -> Result<(), ConsoleError> {
        let mut last_draw = Instant::now() - Duration::from_secs(1);
        loop {
            console.pump()?;
            if last_draw.elapsed() >= Duration::from_millis(50) {
                terminal.draw(|f| console.draw(f))?;
                last_draw = Instant::now();
            }
            if event::poll(Duration::from_millis(5))?
                && let Event::Key(k) = event::read()?
                && k.kind == KeyEventKind::Press
                && !console.key(k.code)
            {
                return Ok(());
            }
        }
    })();
    ratatui::restore();
    if let Some((mut w, _)) = console.recording.take() {
        let _ = w.flush();
    }
    if let Some(w) = console.record_inputs.as_mut() {
        let _ = w.flush();
    }
    result
}
