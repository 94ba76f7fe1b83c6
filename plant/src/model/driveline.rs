//! The driveline: bearing damping of the PSD's members and the wheels, and
//! the propeller shaft (eq. 10's torque path), a spring integrated by the
//! trapezoidal rule so it neither makes nor loses energy, with its damper.
use super::system::{Dir, Lin, Vec6};
use super::{CARRIER, FRONT, Plant, REAR, RING, State};

/// The driveline's contributions to a step.
pub(super) struct DrivelineTerms {
    /// Sun, carrier, ring, rear and front wheel bearings.
    pub dampers: [Lin; 5],
    /// The shaft's spring (twist u = ω_r − i ω_w).
    pub spring: Lin,
    /// The shaft's damper.
    pub shaft_damper: Lin,
}

impl DrivelineTerms {
    /// Direction of the shaft's twist rate.
    pub fn shaft_direction(&self) -> Dir {
        self.spring.g
    }

    /// Torque in the shaft over the step (positive driving the wheels).
    pub fn shaft_torque_nm(&self, dv: &Vec6) -> f64 {
        -(self.spring.applied(dv) + self.shaft_damper.applied(dv))
    }
}

impl Plant {
    /// The driveline's terms at the step's start.
    pub(super) fn driveline_terms(&self, s0: &State, v: &Vec6, dt_s: f64) -> DrivelineTerms {
        let p = &self.params;
        let c_psd = p.psd.bearing_damping_nm_s_per_rad;
        let c_wb = p.driveline.wheel_bearing_damping_nm_s_per_rad;
        let g_sun = self.g_sun();
        let w_sun = g_sun.dot(v);
        let dampers = [
            Lin { g: g_sun, f0: -c_psd * w_sun, df: -c_psd },
            Lin { g: Dir::unit(CARRIER), f0: -c_psd * v[CARRIER], df: -c_psd },
            Lin { g: Dir::unit(RING), f0: -c_psd * v[RING], df: -c_psd },
            Lin { g: Dir::unit(REAR), f0: -c_wb * v[REAR], df: -c_wb },
            Lin { g: Dir::unit(FRONT), f0: -c_wb * v[FRONT], df: -c_wb },
        ];
        let i_fd = p.driveline.final_drive_ratio;
        let g_sh = Dir::pair(RING, 1.0, REAR, -i_fd);
        let u0 = g_sh.dot(v);
        let k_sh = p.driveline.propeller_shaft_stiffness_nm_per_rad;
        let c_sh = p.driveline.propeller_shaft_damping_nm_s_per_rad;
        DrivelineTerms {
            dampers,
            spring: Lin { g: g_sh, f0: -k_sh * (s0.shaft_twist_rad + 0.5 * dt_s * u0), df: -k_sh * dt_s / 4.0 },
            shaft_damper: Lin { g: g_sh, f0: -c_sh * u0, df: -c_sh },
        }
    }
}
