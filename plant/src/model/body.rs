//! The vehicle body, eq. (9): aerodynamic drag against the air speed
//! (V − V_D, with a tail wind V_D) and the grade.
use super::system::{Dir, Lin, Vec6};
use super::{BODY, Environment, Plant};

/// The body's road-load contributions to a step.
pub(super) struct BodyTerms {
    pub aero: Lin,
    pub grade: Lin,
}

impl Plant {
    /// Aero drag and grade at the step's start.
    pub(super) fn body_terms(&self, v: &Vec6, env: &Environment) -> BodyTerms {
        let vb = &self.params.vehicle;
        let v_air = v[BODY] - env.wind_speed_mps;
        let k_aero = 0.5 * vb.air_density_kg_m3 * vb.drag_coefficient * vb.frontal_area_m2;
        BodyTerms {
            aero: Lin {
                g: Dir::unit(BODY),
                f0: -k_aero * v_air * libm::fabs(v_air),
                df: -2.0 * k_aero * libm::fabs(v_air),
            },
            // the step's grade (`refresh_cache`)
            grade: Lin { g: Dir::unit(BODY), f0: self.cache.grade_force_n, df: 0.0 },
        }
    }

    /// The grade's force along the road, eq. (9): −m g sin β, β = atan(grade).
    pub(super) fn grade_force_n(&self, grade_pct: f64) -> f64 {
        let vb = &self.params.vehicle;
        let beta = libm::atan(grade_pct / 100.0);
        -vb.mass_kg * vb.gravity_m_s2 * libm::sin(beta)
    }
}
