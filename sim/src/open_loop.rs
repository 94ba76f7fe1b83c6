//! The paper's three runs open loop: Table 1's settings (the ECU's own
//! [`hev_ecu::table1::command`]) applied straight to the plant, with no
//! controller and no bus, as the paper's GUI sliders would.
use hev_ecu::table1::{self, ManualSliders};
use hev_ecu::{Calibration, Mode};
use hev_plant::runs::{RunResult, run_open_loop};
use hev_plant::{Actuators, Environment, StepError, VehicleParams};

use crate::plant_node::actuators_from;

/// One of the paper's runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PaperRun {
    /// Fig. 7: ICE only at 30 % throttle.
    EngineDrive,
    /// Fig. 8: Charging at 5 % throttle, the car held, SOC 50 %.
    Recharge,
    /// Fig. 9: Synergy at 30 % throttle.
    Synergy,
}

impl PaperRun {
    /// All three, in the paper's order.
    pub const ALL: [PaperRun; 3] = [PaperRun::EngineDrive, PaperRun::Recharge, PaperRun::Synergy];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            PaperRun::EngineDrive => "engine-drive",
            PaperRun::Recharge => "recharge",
            PaperRun::Synergy => "synergy",
        }
    }

    /// From the command-line name.
    pub fn from_name(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|r| r.name() == s)
    }

    /// Table 1's mode of the run.
    pub fn mode(self) -> Mode {
        match self {
            PaperRun::EngineDrive => Mode::IceOnly,
            PaperRun::Recharge => Mode::Charging,
            PaperRun::Synergy => Mode::Synergy,
        }
    }

    /// The paper's throttle for the run.
    pub fn throttle_pct(self) -> f32 {
        match self {
            PaperRun::Recharge => 5.0,
            _ => 30.0,
        }
    }

    /// Table 1's actuator settings for this run, with the default
    /// calibration. Open loop there is no regulator: the MG's drive holds a
    /// fixed armature current, the calibration's charge current (generating)
    /// in Recharge and its reaction current in Synergy.
    pub fn actuators(self) -> Actuators {
        let cal = Calibration::default();
        let mut a = actuators_from(&table1::command(self.mode(), &cal, self.throttle_pct(), &ManualSliders::RELEASED));
        a.mg_current_cmd_a = match self {
            PaperRun::EngineDrive => 0.0,
            PaperRun::Recharge => -(cal.charge_current_a as f64),
            PaperRun::Synergy => -(cal.synergy_current_a as f64),
        };
        a
    }

    /// Default length of the run.
    pub fn default_duration_s(self) -> f64 {
        match self {
            PaperRun::Recharge => 20.0,
            _ => 40.0,
        }
    }

    /// Runs it for `duration_s`, sampled every 10 ms.
    pub fn run(self, params: &VehicleParams, duration_s: f64) -> Result<RunResult, StepError> {
        run_open_loop(params, &self.actuators(), &Environment::default(), duration_s, 0.01)
    }
}

/// The car's charge-path efficiency: chemical energy stored in the cells
/// per unit of engine shaft work in steady Charging (the Recharge run's
/// settings, the car held, the engine governed, the MG generating at the
/// calibration's current), measured over seconds 2 to 4, after the bands,
/// the lock-up and the regulator have settled. It prices battery energy in
/// fuel for the charge-balance correction
/// ([`hev_plant::runs::Summary::corrected`]). 4000 steps: cheap enough to
/// compute wherever a summary is printed.
pub fn charge_path_efficiency(params: &VehicleParams) -> Result<f64, StepError> {
    let mut plant = hev_plant::Plant::new(params.clone());
    let (act, env) = (PaperRun::Recharge.actuators(), Environment::default());
    let steps = (2.0 / params.solver.step_s).round() as usize;
    for _ in 0..steps {
        plant.advance(&act, &env)?;
    }
    let e1 = *plant.energy();
    for _ in 0..steps {
        plant.advance(&act, &env)?;
    }
    let e2 = *plant.energy();
    let (engine, chem) = (e2.engine_j - e1.engine_j, e2.battery_chemical_j - e1.battery_chemical_j);
    Ok(if engine > 0.0 { (-chem / engine).max(0.0) } else { 0.0 })
}
