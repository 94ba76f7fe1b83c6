//! The two text panels: the driver and the ECU, and the car.
use embedded_can::nb::Can;
use hev_protocol::messages::{
    DriverCommandManualMgSwitch, EcuActuatorCommand, EcuStatus, PlantBattery, PlantBrakes, PlantEnergy, PlantEngine,
    PlantMotorGenerator, PlantPsd, PlantVehicle,
};
use ratatui::text::{Line, Span};

use crate::app::Console;
use crate::theme;

/// A signal with its unit, or `--` while its message is not fresh.
fn fmt<B: Can>(c: &Console<B>, id: u16, sig: &str, digits: usize, unit: &str) -> String
where
    B::Error: std::fmt::Debug,
{
    match c.value(id, sig) {
        Some(v) => format!("{v:>8.digits$} {unit}"),
        None => format!("{:>8} {unit}", "--"),
    }
}

/// The fault bits set in the latest fresh ECU_Status.
fn active_faults<B: Can>(c: &Console<B>) -> Vec<&'static str>
where
    B::Error: std::fmt::Debug,
{
    let Some(m) = c.signals.fresh(EcuStatus::ID) else { return Vec::new() };
    m.spec()
        .signals
        .iter()
        .filter(|x| x.name.starts_with("Fault") && x.get_raw(m.as_bytes()) != 0)
        .map(|x| x.name.trim_start_matches("Fault"))
        .collect()
}

/// The left panel: the driver's inputs, the ECU's mode, commands and faults.
pub(super) fn driver_ecu_lines<B: Can>(c: &Console<B>) -> Vec<Line<'static>>
where
    B::Error: std::fmt::Debug,
{
    let i = &c.inputs;
    let s = &c.signals;
    let req = i.request.name().unwrap_or("?");
    let mode = s.choice(EcuStatus::ID, "ActiveMode").or_else(|| s.choice(EcuActuatorCommand::ID, "CmdActiveMode"));
    let faults = active_faults(c);
    let stale = s.stale();
    let mg = match i.mg_switch {
        DriverCommandManualMgSwitch::Unknown(_) => "GROUNDED",
        other => other.name().unwrap_or("GROUNDED"),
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
            Span::styled(mode.unwrap_or("--").to_string(), theme::MODE),
            Span::raw(format!("  MIL {}", if c.value(EcuStatus::ID, "MilOn") == Some(1.0) { "ON" } else { "off" })),
        ]),
        Line::from(format!(
            "Cmd: sun{} ring{}",
            fmt(c, EcuActuatorCommand::ID, "SunBandForceCmd", 0, "N"),
            fmt(c, EcuActuatorCommand::ID, "RingBandForceCmd", 0, "N")
        )),
        Line::from(format!(
            "Cmd: MG {}  thr{}",
            s.choice(EcuActuatorCommand::ID, "MgSwitchCmd").unwrap_or("--"),
            fmt(c, EcuActuatorCommand::ID, "EngineThrottleCmd", 1, "%")
        )),
        Line::from(format!(
            "DTCs {}  Faults {}",
            c.value(EcuStatus::ID, "DtcCount").map(|v| format!("{v:.0}")).unwrap_or("--".into()),
            if faults.is_empty() { "none".to_string() } else { faults.join(",") }
        )),
        Line::from(format!(
            "E2E errors {}  out of range {}  unknown IDs {}  overruns {}",
            s.e2e_errors(),
            s.range_errors(),
            s.unknown,
            c.overruns
        )),
        Line::from(if stale.is_empty() {
            "Timed out: none".to_string()
        } else {
            format!("Timed out ({}): {}", stale.len(), stale.join(","))
        }),
        Line::from(c.status.clone()),
    ]
}

/// The right panel: the plant's signals.
pub(super) fn car_lines<B: Can>(c: &Console<B>) -> Vec<Line<'static>>
where
    B::Error: std::fmt::Debug,
{
    vec![
        Line::from(format!("Engine  {}", fmt(c, PlantEngine::ID, "EngineSpeed", 0, "rpm"))),
        Line::from(format!("MG      {}", fmt(c, PlantMotorGenerator::ID, "MgSpeed", 0, "rpm"))),
        Line::from(format!("Sun     {}", fmt(c, PlantPsd::ID, "SunSpeed", 0, "rpm"))),
        Line::from(format!("Carrier {}", fmt(c, PlantPsd::ID, "CarrierSpeed", 0, "rpm"))),
        Line::from(format!("Ring    {}", fmt(c, PlantPsd::ID, "RingSpeed", 0, "rpm"))),
        Line::from(format!("Vehicle {}", fmt(c, PlantVehicle::ID, "VehicleSpeed", 1, "km/h"))),
        Line::from(format!("SOC     {}", fmt(c, PlantBattery::ID, "BatterySoc", 2, "%"))),
        Line::from(format!(
            "Battery{}{}",
            fmt(c, PlantBattery::ID, "BatteryVoltage", 1, "V"),
            fmt(c, PlantBattery::ID, "BatteryCurrent", 1, "A")
        )),
        Line::from(format!("Fuel    {}", fmt(c, PlantEnergy::ID, "FuelRate", 2, "g/s"))),
        Line::from(format!(
            "Bands  {}{}",
            fmt(c, PlantBrakes::ID, "SunBandForce", 0, "N"),
            fmt(c, PlantBrakes::ID, "RingBandForce", 0, "N")
        )),
    ]
}
