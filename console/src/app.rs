//! The console's state: the DRIVER node's inputs and what it has seen on
//! the bus. `pump` sends what is due and takes what arrived; a key maps to
//! an [`Action`], and an action changes the state. Drawing (`ui`) reads
//! the state and nothing else.
use std::time::{Duration, Instant};

use embedded_can::{Frame, nb::Can};
use hev_protocol::messages::{
    DriverCommandManualMgSwitch, DriverCommandModeRequest, PlantBattery, PlantEngine, PlantMotorGenerator, PlantVehicle,
};
use ratatui::crossterm::event::KeyCode;

use crate::ConsoleError;
use crate::history::{History, HistoryPoint};
use crate::recorder::Recorder;
use crate::signals::SignalStore;
use crate::traffic::{MonitorRow, NODE_FILTERS, TrafficStats};
pub use hev_sim::driver_node::DriverInputs;
use hev_sim::driver_node::DriverNode;

/// What a key asks for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// Leave the console.
    Quit,
    /// Throttle up or down, %.
    Throttle(f32),
    /// A mode request.
    Request(DriverCommandModeRequest),
    /// Key on or off.
    ToggleKey,
    /// MANUAL's sun band slider, N.
    SunBand(f32),
    /// MANUAL's ring band slider, N.
    RingBand(f32),
    /// MANUAL's MG switch: grounded → forward → reverse → grounded.
    NextMgSwitch,
    /// Road grade, %.
    Grade(f32),
    /// Wind speed, m/s.
    Wind(f32),
    /// Start or stop a trace of the bus.
    ToggleRecording,
    /// The bus monitor in place of the charts, or back.
    ToggleMonitor,
    /// Freeze the bus monitor, or let it run.
    TogglePause,
    /// The bus monitor's next node filter.
    NextNodeFilter,
}

/// The key's action, if it has one.
pub fn action(code: KeyCode) -> Option<Action> {
    use DriverCommandModeRequest as R;
    Some(match code {
        KeyCode::Char('q') | KeyCode::Esc => Action::Quit,
        KeyCode::Up => Action::Throttle(5.0),
        KeyCode::Down => Action::Throttle(-5.0),
        KeyCode::Char('a') => Action::Request(R::Auto),
        KeyCode::Char('c') => Action::Request(R::Charging),
        KeyCode::Char('i') => Action::Request(R::IceOnly),
        KeyCode::Char('s') => Action::Request(R::Synergy),
        KeyCode::Char('m') => Action::Request(R::Manual),
        KeyCode::Char('k') => Action::ToggleKey,
        KeyCode::Char('[') => Action::SunBand(-250.0),
        KeyCode::Char(']') => Action::SunBand(250.0),
        KeyCode::Char('{') => Action::RingBand(-250.0),
        KeyCode::Char('}') => Action::RingBand(250.0),
        KeyCode::Char('g') => Action::NextMgSwitch,
        KeyCode::Left => Action::Grade(-1.0),
        KeyCode::Right => Action::Grade(1.0),
        KeyCode::Char('w') => Action::Wind(-1.0),
        KeyCode::Char('W') => Action::Wind(1.0),
        KeyCode::Char('r') => Action::ToggleRecording,
        KeyCode::Char('b') => Action::ToggleMonitor,
        KeyCode::Char('p') => Action::TogglePause,
        KeyCode::Char('n') => Action::NextNodeFilter,
        _ => return None,
    })
}

/// The console's state.
pub struct Console<B: Can> {
    bus: B,
    pub(crate) name: String,
    /// The driver's inputs.
    pub inputs: DriverInputs,
    driver: DriverNode,
    pub(crate) signals: SignalStore,
    /// Receive overruns the bus reported (frames lost before they were read).
    pub(crate) overruns: u64,
    last_rx: Option<Instant>,
    pub(crate) history: History,
    start: Instant,
    last_history: Instant,
    pub(crate) recorder: Recorder,
    /// What the last action had to say (a trace saved).
    pub(crate) status: String,
    traffic: TrafficStats,
    /// The bus monitor in place of the charts.
    pub monitor: bool,
    /// The bus monitor frozen: the rows when `p` was pressed.
    pub(crate) paused: Option<Vec<MonitorRow>>,
    node_filter: usize,
    /// Watches only: sends no DRIVER frames (another node drives).
    listen_only: bool,
}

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
            signals: SignalStore::default(),
            overruns: 0,
            last_rx: None,
            history: History::default(),
            start: now,
            last_history: now,
            recorder: Recorder::new(record_inputs, name.replace(' ', "-")),
            status: String::new(),
            traffic: TrafficStats::default(),
            monitor: false,
            paused: None,
            node_filter: 0,
            listen_only: false,
        }
    }

    /// The interface its traces name on every line (default: the bus's
    /// name), so that `canplayer` replays them with no mapping.
    pub fn with_trace_channel(mut self, channel: &str) -> Self {
        self.recorder.set_channel(channel);
        self
    }

    /// Watches the bus without driving, as a CAN tool's listen-only mode:
    /// no DRIVER frames go out, so the console can sit beside a plant that
    /// plays its scenario's driver (the soak's bus monitor).
    pub fn listen_only(mut self) -> Self {
        self.listen_only = true;
        self
    }

    fn send_due(&mut self) -> Result<(), ConsoleError> {
        if self.listen_only {
            return Ok(());
        }
        let now_ms = self.start.elapsed().as_millis() as u64;
        for m in self.driver.frames_due(now_ms, &self.inputs) {
            if let Some(f) = hev_protocol::to_frame::<B::Frame>(&m) {
                nb::block!(self.bus.transmit(&f)).map_err(|e| ConsoleError::Bus(format!("{}: {e:?}", self.name)))?;
            }
            self.recorder.frame(m.spec().id, m.as_bytes(), true);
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
            self.recorder.frame(id, &data, false);
            self.traffic.count(id, &data, now);
            self.signals.take(id, &data, now);
        }
        if now.duration_since(self.last_history) >= Duration::from_millis(100) {
            self.last_history = now;
            let get = |id: u16, sig: &str| self.value(id, sig).unwrap_or(f64::NAN);
            self.history.push(HistoryPoint {
                t_s: now.duration_since(self.start).as_secs_f64(),
                engine_rpm: get(PlantEngine::ID, "EngineSpeed"),
                mg_rpm: get(PlantMotorGenerator::ID, "MgSpeed"),
                vehicle_kph: get(PlantVehicle::ID, "VehicleSpeed"),
                soc_pct: get(PlantBattery::ID, "BatterySoc"),
            });
        }
        Ok(())
    }

    /// A signal's physical value, if its message is fresh.
    pub fn value(&self, id: u16, signal: &str) -> Option<f64> {
        self.signals.value(id, signal)
    }

    /// Whether nothing arrived for half a second.
    pub fn silent(&self) -> bool {
        self.last_rx.is_none_or(|t| t.elapsed() > Duration::from_millis(500))
    }

    /// Applies a key; false to quit.
    pub fn key(&mut self, code: KeyCode) -> bool {
        action(code).is_none_or(|a| self.apply(a))
    }

    /// Carries out an action; false to quit.
    pub fn apply(&mut self, a: Action) -> bool {
        let i = &mut self.inputs;
        match a {
            Action::Quit => return false,
            Action::Throttle(d) => i.throttle_pct = (i.throttle_pct + d).clamp(0.0, 100.0),
            Action::Request(r) => i.request = r,
            Action::ToggleKey => i.key_on = !i.key_on,
            Action::SunBand(d) => i.sun_band_force_n = (i.sun_band_force_n + d).clamp(0.0, 8000.0),
            Action::RingBand(d) => i.ring_band_force_n = (i.ring_band_force_n + d).clamp(0.0, 8000.0),
            Action::NextMgSwitch => {
                i.mg_switch = match i.mg_switch {
                    DriverCommandManualMgSwitch::Grounded => DriverCommandManualMgSwitch::Forward,
                    DriverCommandManualMgSwitch::Forward => DriverCommandManualMgSwitch::Reverse,
                    _ => DriverCommandManualMgSwitch::Grounded,
                }
            }
            Action::Grade(d) => i.grade_pct = (i.grade_pct + d).clamp(-30.0, 30.0),
            Action::Wind(d) => i.wind_speed_mps = (i.wind_speed_mps + d).clamp(-50.0, 50.0),
            Action::ToggleRecording => self.status = self.recorder.toggle(),
            Action::ToggleMonitor => self.monitor = !self.monitor,
            Action::TogglePause => {
                self.paused = if self.paused.is_some() { None } else { Some(self.monitor_rows()) };
            }
            Action::NextNodeFilter => self.node_filter = (self.node_filter + 1) % NODE_FILTERS.len(),
        }
        true
    }

    /// The node the bus monitor shows.
    pub(crate) fn node_filter(&self) -> &'static str {
        NODE_FILTERS[self.node_filter % NODE_FILTERS.len()]
    }

    /// The bus monitor's rows now: every ID seen (of the filtered node),
    /// with its count, and its rate, period and jitter over the last 2 s.
    pub fn monitor_rows(&self) -> Vec<MonitorRow> {
        self.traffic.rows(self.node_filter())
    }

    /// Writes out the traces.
    pub(crate) fn flush(&mut self) {
        self.recorder.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_map_to_actions_and_actions_keep_the_inputs_in_range() {
        assert_eq!(action(KeyCode::Char('q')), Some(Action::Quit));
        assert_eq!(action(KeyCode::Char('x')), None);
        let bus = hev_sim::bus::Loopback::new(16).port();
        let mut c = Console::new(bus, "test", None);
        for _ in 0..30 {
            assert!(c.key(KeyCode::Up));
        }
        assert_eq!(c.inputs.throttle_pct, 100.0, "throttle held at 100 %");
        for _ in 0..40 {
            c.key(KeyCode::Char('}'));
        }
        assert_eq!(c.inputs.ring_band_force_n, 8000.0);
        c.key(KeyCode::Char('s'));
        assert_eq!(c.inputs.request, DriverCommandModeRequest::Synergy);
        c.key(KeyCode::Char('g'));
        c.key(KeyCode::Char('g'));
        assert_eq!(c.inputs.mg_switch, DriverCommandManualMgSwitch::Reverse);
        for _ in 0..40 {
            c.key(KeyCode::Left);
        }
        assert_eq!(c.inputs.grade_pct, -30.0);
        c.key(KeyCode::Char('n'));
        assert_eq!(c.node_filter(), "DRIVER");
        assert!(!c.key(KeyCode::Esc), "Esc quits");
    }

    #[test]
    fn a_listen_only_console_sends_nothing_and_still_sees_the_bus() {
        use embedded_can::StandardId;
        let bus = hev_sim::bus::Loopback::new(64);
        let (mut plant, mut watcher) = (bus.port(), bus.port());
        let mut listening = Console::new(bus.port(), "test", None).listen_only();
        let mut driving = Console::new(bus.port(), "test", None);
        let id = |raw| StandardId::new(raw).map(embedded_can::Id::Standard).unwrap();
        plant.transmit(&Frame::new(id(PlantVehicle::ID), &[0; 8]).unwrap()).unwrap();
        listening.pump().unwrap();
        driving.pump().unwrap();
        assert_eq!(listening.monitor_rows().len(), 1, "it saw the plant's frame");
        // the driving console's DRIVER_Command reached the bus, the listening one's never did
        let mut ids = Vec::new();
        while let Ok(f) = watcher.receive() {
            ids.push(f.id());
        }
        // (DRIVER_Command and DRIVER_Environment, once each: one console's)
        let driver = [hev_protocol::messages::DriverCommand::ID, hev_protocol::messages::DriverEnvironment::ID];
        assert_eq!(ids, [id(PlantVehicle::ID), id(driver[0]), id(driver[1])]);
    }
}
