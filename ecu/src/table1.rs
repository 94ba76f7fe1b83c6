//! Table 1 of the paper: what each mode sets on the actuators, as one pure
//! function. The controller calls it for its target; the open-loop runs
//! (`hev run --open-loop`) call it to apply the same settings directly.
//!
//! | mode      | sun band BB2 | ring band BB1 | MG switch | lock-up |
//! |-----------|--------------|---------------|-----------|---------|
//! | Charging  | off          | on            | forward (generating) | on |
//! | ICE only  | on           | off           | grounded  | off |
//! | Synergy   | off          | off           | reverse (motoring) | off |
//!
//! The lock-up clutch is the model's addition (`docs/contradictions.md`):
//! Fig. 8 shows the carrier at engine speed in Charging.
use crate::{Calibration, Command, MgSwitch, Mode};

/// The driver's MANUAL sliders (the paper's GUI).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ManualSliders {
    /// Sun-side band BB2.
    pub sun_band_force_n: f32,
    /// Ring-side band BB1.
    pub ring_band_force_n: f32,
    /// MG switch.
    pub mg_switch: MgSwitch,
}

impl ManualSliders {
    /// Everything released, MG grounded.
    pub const RELEASED: ManualSliders =
        ManualSliders { sun_band_force_n: 0.0, ring_band_force_n: 0.0, mg_switch: MgSwitch::Grounded };
}

/// The actuator settings of `mode` with the driver's throttle, before the
/// interlocks and ramps: Table 1 for Charging, ICE only and Synergy; the
/// sliders in MANUAL; everything released otherwise.
pub fn command(mode: Mode, cal: &Calibration, throttle_pct: f32, manual: &ManualSliders) -> Command {
    let released = |mg_switch| Command {
        sun_band_force_n: 0.0,
        ring_band_force_n: 0.0,
        lockup_force_n: 0.0,
        throttle_pct,
        mg_switch,
        mg_current_a: 0.0,
        engine_run: true,
    };
    match mode {
        Mode::Startup | Mode::Safe => Command::SAFE,
        // Key off, or AUTO's engine stop: the ignition too.
        Mode::Standby | Mode::EngineStop => Command { engine_run: false, ..Command::SAFE },
        Mode::Charging => Command {
            ring_band_force_n: cal.ring_band_apply_n,
            lockup_force_n: cal.lockup_apply_n,
            ..released(MgSwitch::Forward)
        },
        Mode::IceOnly => Command { sun_band_force_n: cal.sun_band_apply_n, ..released(MgSwitch::Grounded) },
        Mode::Synergy => released(MgSwitch::Reverse),
        Mode::Manual => Command {
            sun_band_force_n: manual.sun_band_force_n,
            ring_band_force_n: manual.ring_band_force_n,
            ..released(manual.mg_switch)
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table1_rows() {
        let cal = Calibration::default();
        let m = ManualSliders::RELEASED;
        let c = command(Mode::Charging, &cal, 5.0, &m);
        assert_eq!(
            (c.sun_band_force_n, c.ring_band_force_n, c.mg_switch),
            (0.0, cal.ring_band_apply_n, MgSwitch::Forward)
        );
        assert_eq!(c.lockup_force_n, cal.lockup_apply_n);
        let c = command(Mode::IceOnly, &cal, 30.0, &m);
        assert_eq!(
            (c.sun_band_force_n, c.ring_band_force_n, c.mg_switch),
            (cal.sun_band_apply_n, 0.0, MgSwitch::Grounded)
        );
        assert_eq!((c.lockup_force_n, c.throttle_pct), (0.0, 30.0));
        let c = command(Mode::Synergy, &cal, 30.0, &m);
        assert_eq!((c.sun_band_force_n, c.ring_band_force_n, c.mg_switch), (0.0, 0.0, MgSwitch::Reverse));
        for mode in [Mode::Startup, Mode::Safe] {
            assert_eq!(command(mode, &cal, 50.0, &m), Command::SAFE);
        }
        assert_eq!(command(Mode::Standby, &cal, 50.0, &m), Command { engine_run: false, ..Command::SAFE });
    }
}
