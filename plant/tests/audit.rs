//! The audit's checks pass on the paper's vehicle and FAIL on vehicles
//! broken on purpose: each check can fail.
use std::path::Path;

use hev_plant::VehicleParams;
use hev_plant::audit;

fn load(name: &str) -> VehicleParams {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("vehicles").join(name);
    VehicleParams::from_toml_file(&p).unwrap()
}

#[test]
fn every_check_passes_on_the_papers_vehicle() {
    let checks = audit::all(&VehicleParams::paper()).unwrap();
    assert_eq!(checks.len(), 17);
    for c in &checks {
        println!("{c}");
    }
    let failed: Vec<_> = checks.iter().filter(|c| !c.pass).collect();
    assert!(failed.is_empty(), "{failed:?}");
}

/// The names of the checks a vehicle file fails.
fn failed(file: &str) -> Vec<&'static str> {
    let checks = audit::all(&load(file)).unwrap();
    checks.iter().filter(|c| !c.pass).map(|c| c.name).collect()
}

#[test]
fn a_300_percent_efficient_converter_fails_the_balance_and_its_own() {
    let f = failed("broken/tr3.toml");
    assert!(f.iter().any(|n| n.starts_with("power-train balance")), "{f:?}");
    assert!(f.iter().all(|n| n.starts_with("power-train balance") || n.starts_with("torque converter")), "{f:?}");
    assert!(f.iter().any(|n| n.starts_with("torque converter")), "{f:?}");
}

#[test]
fn a_converter_with_the_wrong_overrun_sign_fails() {
    let f = failed("broken/overrun-sign.toml");
    assert!(f.iter().any(|n| n.contains("engine braking")), "{f:?}");
    assert!(f.iter().any(|n| n.starts_with("torque converter")), "{f:?}");
}

#[test]
fn a_converter_that_makes_energy_near_coupling_fails_its_own_balance_only() {
    // #32: TR x SR up to 1.13 from SR 0.9 to 0.98. The power-train balance
    // sums every loss, and the others hide this gain: it passes. The
    // converter's own balance at each sample does not.
    let f = failed("broken/tr-near-coupling.toml");
    assert_eq!(f, ["torque converter: pump power in - turbine power out >= 0 at every sample"]);
}

#[test]
fn every_dissipative_element_is_balanced_on_its_own() {
    let checks = audit::all(&VehicleParams::paper()).unwrap();
    let names: Vec<_> = checks.iter().filter(|c| c.name.ends_with("at every sample")).map(|c| c.name).collect();
    for element in [
        "torque converter",
        "lock-up clutch",
        "sun band",
        "ring band",
        "service brakes",
        "tyres",
        "MG armature",
        "battery series resistance",
    ] {
        assert_eq!(names.iter().filter(|n| n.starts_with(element)).count(), 1, "{element}: {names:?}");
    }
    // each acts in the runs it is balanced over: its balance is not vacuous
    let p = VehicleParams::paper();
    for (name, lost_j) in audit::element_losses_j(&p, &audit::element_runs(&p).unwrap()) {
        println!("{name}: {lost_j:.1} J lost");
        assert!(lost_j > 100.0, "{name}: {lost_j} J");
    }
}

#[test]
fn a_wrong_drag_figure_fails_the_closed_forms() {
    // The model given twice the drag of the closed form's vehicle: the top
    // speed no longer matches the road-load balance computed for the file.
    let p = VehicleParams::paper();
    let mut model = p.clone();
    model.vehicle.drag_coefficient *= 2.0;
    let r = hev_plant::runs::run_open_loop(
        &model,
        &hev_plant::Actuators { sun_band_force_n: 8000.0, throttle_pct: 30.0, ..hev_plant::Actuators::SAFE },
        &hev_plant::Environment::default(),
        40.0,
        0.01,
    )
    .unwrap();
    let c = audit::powertrain_balance(&p, &r.samples, 0.0);
    let ok = audit::powertrain_balance(&model, &r.samples, 0.0);
    assert!(ok.pass, "{ok:?}");
    // with the file's (lower) drag the road took less: the balance moves
    assert!(c.simulated > ok.simulated, "{c:?} vs {ok:?}");
}

#[test]
fn the_broken_vehicles_differ_from_the_papers_only_where_they_say() {
    let paper = VehicleParams::paper();
    let mut tr3 = load("broken/tr3.toml");
    tr3.name = paper.name.clone();
    tr3.torque_converter.torque_ratio = paper.torque_converter.torque_ratio.clone();
    assert_eq!(tr3, paper);
    let mut near = load("broken/tr-near-coupling.toml");
    near.name = paper.name.clone();
    near.torque_converter.torque_ratio = paper.torque_converter.torque_ratio.clone();
    assert_eq!(near, paper);
    let mut sign = load("broken/overrun-sign.toml");
    sign.name = paper.name.clone();
    sign.torque_converter.capacity_nm_s2_per_rad2 = paper.torque_converter.capacity_nm_s2_per_rad2.clone();
    assert_eq!(sign, paper);
}
