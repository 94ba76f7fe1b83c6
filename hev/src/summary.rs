//! The summary of a run that `hev run`, `hev plant` and `hev fil` print:
//! settled values, Table 2's figures raw and corrected for the battery.
use hev_plant::runs::{Summary, summarise};
use hev_sim::results::FuelBasis;

/// The summary's header line.
pub const SUMMARY_HEADER: &str = "run               engine        MG    vehicle       SOC         fuel     g/kWh     km/L    g/kWh*   km/L*  battery  modes";

/// What the summary's starred columns mean.
pub const SUMMARY_FOOTER: &str = "  * fuel corrected for the battery's net energy (SAE J1711: raw if within 1 % of the fuel energy, else the \
     fuel to put it back at the run's engine efficiency and the charge-path efficiency of steady Charging, eta_chg); \
     battery: net energy drawn from the cells";

/// One line of the summary: settled values, Table 2's figures raw and
/// corrected for the charge balance, the mode sequence.
pub fn summary_line(name: &str, r: &hev_plant::runs::RunResult, modes: &[&str], basis: &FuelBasis) -> String {
    let mut seq: Vec<&str> = Vec::new();
    for m in modes {
        if seq.last() != Some(m) {
            seq.push(m);
        }
    }
    summary_line_of(name, &summarise(r), &seq.join(" > "), basis)
}

/// [`summary_line`] from a summary taken as the run went and its mode
/// sequence already joined (a plant process keeps no time series).
pub fn summary_line_of(name: &str, s: &Summary, mode_sequence: &str, basis: &FuelBasis) -> String {
    let c = basis.correct(s);
    let opt = |v: Option<f64>, p: usize| v.map(|x| format!("{x:.p$}")).unwrap_or_else(|| "-".into());
    let km_per_l = if s.rolled_back { "rolled back".to_string() } else { opt(s.mileage_km_per_l, 2) };
    format!(
        "{:<14} {:>5.0} rpm {:>5.0} rpm {:>6.1} km/h {:>4.1}->{:<4.1} {:>8.1} g {:>9} {:>8} {:>9} {:>7} {:>5.0} kJ  {}",
        name,
        s.settled_engine_speed_rpm,
        s.settled_mg_speed_rpm,
        s.final_vehicle_speed_kph,
        s.soc_start_pct,
        s.soc_end_pct,
        s.fuel_used_g,
        opt(s.fuel_consumption_g_per_kwh, 1),
        km_per_l,
        opt(c.fuel_consumption_g_per_kwh, 1),
        opt(c.mileage_km_per_l, 2),
        s.battery_net_kwh * 3600.0,
        mode_sequence
    )
}
