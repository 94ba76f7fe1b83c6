#![allow(clippy::field_reassign_with_default)]
//! The paper's results (MODEL.md §5) and the analytical checks, open loop.
use hev_plant::checks;
use hev_plant::runs::{RunResult, Summary, run_open_loop, summarise};
use hev_plant::{Environment, Plant, VehicleParams};
use hev_sim::open_loop::PaperRun;

fn run(which: PaperRun, params: &VehicleParams) -> (RunResult, Summary) {
    let r = run_open_loop(params, &which.actuators(), &Environment::default(), which.default_duration_s(), 0.01)
        .expect("run completes");
    let s = summarise(&r);
    (r, s)
}

fn paper() -> VehicleParams {
    VehicleParams::paper()
}

fn with_xi(xi: f64) -> VehicleParams {
    let mut p = paper();
    p.psd.ring_to_sun_ratio = xi;
    p
}

#[test]
fn engine_drive_settles_near_1500_rpm_while_the_car_accelerates() {
    let (r, s) = run(PaperRun::EngineDrive, &paper());
    assert!((r.samples[0].engine_speed_rpm - 800.0).abs() < 1.0, "starts at idle");
    assert!((1400.0..=1600.0).contains(&s.settled_engine_speed_rpm), "{s:?}");
    // accelerating over the whole second half
    let n = r.samples.len();
    let (mid, end) = (r.samples[n / 2].vehicle_speed_kph, r.samples[n - 1].vehicle_speed_kph);
    assert!(end > mid + 2.0 && mid > 10.0, "vehicle {mid} -> {end} km/h");
    assert!(r.samples.iter().all(|x| x.mg_speed_rpm.abs() < 5.0), "sun held by its band");
}

#[test]
fn recharge_holds_the_car_and_charges() {
    let (r, s) = run(PaperRun::Recharge, &paper());
    assert!((1000.0..=1200.0).contains(&s.settled_engine_speed_rpm), "{s:?}");
    let ratio = s.settled_mg_speed_rpm / s.settled_carrier_speed_rpm;
    // the band holds the ring to a creep of well under 1 rpm
    assert!((ratio - 3.0).abs() < 1e-3, "MG = (1 + xi) carrier with the ring held: {ratio}");
    assert!(r.samples.iter().skip(100).all(|x| x.ring_speed_rpm.abs() < 1.0));
    assert!((s.settled_mg_speed_rpm - 3300.0).abs() < 0.05 * 3300.0, "{s:?}");
    assert!(s.soc_end_pct > s.soc_start_pct + 0.05, "SOC rises: {s:?}");
    // Held: the driveline rocks the car as the band closes, a peak of
    // 0.0114 km/h (3 mm/s) at 0.125 ms steps, 0.0100 km/h at the 1 ms
    // step; then it creeps under 1 mm/s (the tyres' slip floor), 4.7 mm
    // in the 20 s. (The bound was 0.01 km/h, under the converged peak: the
    // 1 ms step's error of 0.0018 km/h kept the old step at 0.0099.)
    let peak = r.samples.iter().map(|x| x.vehicle_speed_kph.abs()).fold(0.0, f64::max);
    assert!(peak < 0.02, "vehicle held: peak {peak} km/h");
    let moved_m = r.samples.last().map_or(0.0, |x| x.distance_m.abs());
    assert!(moved_m < 0.01, "vehicle held: moved {moved_m} m");
}

#[test]
fn recharge_with_xi_2_5_gives_fig_8s_3850_rpm() {
    let (_, s) = run(PaperRun::Recharge, &with_xi(2.5));
    assert!((s.settled_engine_speed_rpm - 1100.0).abs() < 0.05 * 1100.0, "{s:?}");
    assert!((s.settled_mg_speed_rpm - 3850.0).abs() < 0.05 * 3850.0, "{s:?}");
    assert!(s.soc_end_pct > s.soc_start_pct, "{s:?}");
}

#[test]
fn synergy_turns_the_mg_backwards_while_the_car_accelerates() {
    let (r, syn) = run(PaperRun::Synergy, &paper());
    assert!((1400.0..=1650.0).contains(&syn.settled_engine_speed_rpm), "{syn:?}");
    // The MG reacts the carrier with a negative torque throughout. At
    // launch the converter spins the carrier up faster than the ring, so
    // the sun turns forwards and the MG generates (power split); the sun
    // turns backwards once the ring outruns (1 + xi)/xi times the carrier
    // (about 26 km/h, 11 s, with the calibration's 150 A), and from there
    // the MG motors: Fig. 9's negative MG speed over the second half.
    let half = r.samples.len() / 2;
    assert!(r.samples.iter().skip(10).all(|x| x.mg_torque_nm < 0.0));
    for x in &r.samples[half..] {
        assert!(x.mg_speed_rpm < -100.0, "MG negative over the second half: {x:?}");
    }
    assert!(r.samples[..half].iter().any(|x| x.mg_speed_rpm > 100.0), "the launch generates");
    let n = r.samples.len();
    assert!(r.samples[n - 1].vehicle_speed_kph > r.samples[n / 2].vehicle_speed_kph + 2.0);
}

/// The fuel figures count the battery: the correction adds the fuel that
/// would put the net battery energy back, at the run's own engine
/// efficiency and the charge-path efficiency of steady Charging, recomputed
/// here from the energy accounts (not from the summary's own fields).
#[test]
fn table_2_counts_the_battery_energy() {
    let p = paper();
    let eta_chg = hev_sim::open_loop::charge_path_efficiency(&p).unwrap();
    assert!((0.3..0.95).contains(&eta_chg), "charge path {eta_chg}");
    let lhv = p.engine.fuel_lower_heating_value_mj_per_kg;
    for which in PaperRun::ALL {
        let (r, s) = run(which, &p);
        let e = r.plant.energy();
        let fuel_j = s.fuel_used_g / 1000.0 * lhv * 1e6;
        let eta_e = e.engine_j / fuel_j;
        let c = s.corrected(eta_chg, p.engine.fuel_density_g_per_l, lhv);
        let share = e.battery_chemical_j / fuel_j;
        assert!((c.net_energy_share - share).abs() < 1e-12, "{which:?}");
        let want = if share.abs() <= 0.01 {
            s.fuel_used_g
        } else {
            (s.fuel_used_g + e.battery_chemical_j / (eta_e * eta_chg) / (lhv * 1e6) * 1000.0).max(0.0)
        };
        assert!((c.corrected_fuel_g - want).abs() < 1e-9 * want.max(1.0), "{which:?}: {c:?} vs {want}");
        match which {
            // ICE only: the MG is grounded and held, no battery energy
            PaperRun::EngineDrive => assert_eq!(c.method, hev_plant::runs::CorrectionMethod::WithinTolerance),
            // charged: the correction credits the fuel
            PaperRun::Recharge => assert!(e.battery_chemical_j < 0.0 && c.corrected_fuel_g < s.fuel_used_g),
            // discharged: the correction charges it
            PaperRun::Synergy => assert!(e.battery_chemical_j > 0.0 && c.corrected_fuel_g > s.fuel_used_g),
        }
    }
}

#[test]
fn eq_7_holds_at_every_sample() {
    for which in PaperRun::ALL {
        for xi in [2.0, 2.5] {
            let (r, _) = run(which, &with_xi(xi));
            let e = checks::eq7_max_rel_error(&r.samples, xi);
            assert!(e < 1e-9, "{which:?} xi {xi}: {e}");
        }
    }
}

#[test]
fn energy_balance_closes_for_every_run() {
    for which in PaperRun::ALL {
        let (r, s) = run(which, &paper());
        assert!(s.energy_residual_rel.abs() < 0.005, "{which:?}: {s:?}");
        let e = r.plant.energy();
        // every loss is a loss
        for (name, v) in [
            ("converter", e.converter_loss_j),
            ("lock-up", e.lockup_clutch_loss_j),
            ("sun band", e.sun_band_loss_j),
            ("ring band", e.ring_band_loss_j),
            ("tyre slip", e.tyre_slip_loss_j),
            ("damping", e.damping_loss_j),
            ("armature", e.armature_loss_j),
            ("battery R", e.battery_resistance_loss_j),
            ("rolling", e.rolling_resistance_j),
            ("aero", e.aero_j),
        ] {
            assert!(v >= -1e-6, "{which:?}: {name} loss is {v} J");
        }
    }
}

#[test]
fn terminal_voltage_follows_eq_2_across_soc() {
    let p = paper();
    let plant = Plant::new(p.clone());
    let b = &p.battery;
    for i in 0..=20 {
        let x = i as f64 / 20.0;
        let want = b.nominal_voltage_v * (1.0 - b.alpha * (1.0 - x) / (1.0 - b.beta * (1.0 - x)));
        assert!((plant.open_circuit_voltage_v(x) - want).abs() < 1e-9);
    }
    // and in a run: terminal = eq. (2) at the sample's SOC minus the series drop
    let (r, _) = run(PaperRun::Synergy, &p);
    let e = checks::eq2_max_error_v(&p, &r.samples);
    assert!(e < 0.05, "{e} V");
}

#[test]
fn mg_no_load_speed_matches_eq_1() {
    let c = checks::mg_no_load_speed(&paper()).unwrap();
    assert!(c.rel_error() < 1e-3, "{c:?}");
}

#[test]
fn coast_down_matches_road_load() {
    let c = checks::coast_down(&paper()).unwrap();
    assert!(c.rel_error() < 0.01, "measured {} vs road load {}", c.simulated, c.expected);
}

#[test]
fn halving_the_step_changes_settled_speeds_by_under_half_a_percent() {
    for which in PaperRun::ALL {
        let p1 = paper();
        let mut p2 = paper();
        p2.solver.substeps = 2;
        let (_, a) = run(which, &p1);
        let (_, b) = run(which, &p2);
        for (name, x, y) in [
            ("engine", a.settled_engine_speed_rpm, b.settled_engine_speed_rpm),
            ("MG", a.settled_mg_speed_rpm, b.settled_mg_speed_rpm),
            ("vehicle", a.final_vehicle_speed_kph, b.final_vehicle_speed_kph),
        ] {
            let scale = x.abs().max(1.0);
            assert!((x - y).abs() / scale < 0.005, "{which:?} {name}: {x} vs {y}");
        }
    }
}

#[test]
fn stiff_band_and_standstill_tyres_stay_stable() {
    // A tiny threshold speed makes eq. (8) nearly a step; the car starts at rest.
    let mut p = paper();
    p.sun_band.threshold_speed_rad_s = 1e-4;
    p.ring_band.threshold_speed_rad_s = 1e-4;
    p.tyre.slip_speed_floor_m_s = 0.01;
    for which in PaperRun::ALL {
        let r = run_open_loop(&p, &which.actuators(), &Environment::default(), 5.0, 0.01).unwrap();
        for x in &r.samples {
            assert!(x.engine_speed_rpm.is_finite() && x.engine_speed_rpm < 8000.0, "{which:?} {x:?}");
            assert!(x.vehicle_speed_kph.abs() < 300.0, "{which:?} {x:?}");
        }
    }
}
