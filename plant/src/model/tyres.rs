//! Tyres, eq. (11): longitudinal slip and the Pacejka-shaped force-slip
//! curve at each axle, the force on the body and its moment on the wheel
//! (eq. 10); rolling resistance as a moment at each axle.
use super::friction::tanh_and_over_x;
use super::system::{Dir, Lin, System, Vec6};
use super::{BODY, FRONT, Plant, REAR};

/// One axle's tyre force, linearised: (wheel index, force, ∂F/∂ω, ∂F/∂V).
type TyreForce = (usize, f64, f64, f64);

/// The tyres' contributions to a step.
pub(super) struct TyreTerms {
    forces: [TyreForce; 2],
    /// Rolling resistance, rear and front.
    pub roll_rear: Lin,
    pub roll_front: Lin,
    /// Slip of the rear and front tyres at the step's start.
    pub slip_rear: f64,
    pub slip_front: f64,
    radius_m: f64,
}

impl TyreTerms {
    /// Adds the tyre forces (body F, wheel −F r) and their Jacobian.
    pub fn add_forces_to(&self, sys: &mut System) {
        let r = self.radius_m;
        for &(wi, f, dfw, dfv) in &self.forces {
            sys.q[wi] -= f * r;
            sys.q[BODY] += f;
            sys.jac[wi][wi] -= dfw * r;
            sys.jac[wi][BODY] -= dfv * r;
            sys.jac[BODY][wi] += dfw;
            sys.jac[BODY][BODY] += dfv;
        }
    }

    /// The rear and front forces on the body over the step (at the solved Δv).
    pub fn applied(&self, dv: &Vec6) -> [f64; 2] {
        self.forces.map(|(wi, f, dfw, dfv)| f + dfw * dv[wi] + dfv * dv[BODY])
    }

    /// Books the energy lost to slip over the step, axle by axle.
    pub fn book_slip(&self, slip_loss_j: &mut f64, dv: &Vec6, vm: &Vec6, dt_s: f64) {
        for &(wi, f, dfw, dfv) in &self.forces {
            let fa = f + dfw * dv[wi] + dfv * dv[BODY];
            *slip_loss_j -= fa * (vm[BODY] - self.radius_m * vm[wi]) * dt_s;
        }
    }
}

impl Plant {
    /// Force, slopes and slip of one tyre at wheel speed `w`, body speed `vx`
    /// and load `fz`. The slip's denominator is the larger of |rω|, |V| and
    /// the slip-speed floor, so it is defined at standstill.
    fn tyre_force(&self, w: f64, vx: f64, fz: f64) -> (f64, f64, f64, f64) {
        let ty = &self.params.tyre;
        let r = self.params.wheel.dynamic_radius_m;
        let rw = r * w;
        let (den, dden_dw, dden_dv) = {
            let (a, b, fl) = (libm::fabs(rw), libm::fabs(vx), ty.slip_speed_floor_m_s);
            if a >= b && a >= fl {
                (a, r * rw.signum(), 0.0)
            } else if b >= fl {
                (b, 0.0, vx.signum())
            } else {
                (fl, 0.0, 0.0)
            }
        };
        // one quotient for the slip and both its derivatives
        let per_den = 1.0 / den;
        let s = (rw - vx) * per_den;
        let ds_dw = (r - s * dden_dw) * per_den;
        let ds_dv = (-1.0 - s * dden_dv) * per_den;
        let x = ty.stiffness_factor_b * s;
        let phi = x - ty.curvature_factor_e * (x - libm::atan(x));
        let ang = ty.shape_factor_c * libm::atan(phi);
        // sin and cos from one argument reduction: the same bits as each alone
        let (sin_ang, cos_ang) = libm::sincos(ang);
        let f = ty.peak_factor_d * fz * sin_ang;
        let dphi_dx = 1.0 - ty.curvature_factor_e * (1.0 - 1.0 / (1.0 + x * x));
        let df_ds =
            ty.peak_factor_d * fz * cos_ang * ty.shape_factor_c / (1.0 + phi * phi) * dphi_dx * ty.stiffness_factor_b;
        (f, df_ds * ds_dw, df_ds * ds_dv, s)
    }

    /// The tyres' terms at the step's start.
    pub(super) fn tyre_terms(&self, v: &Vec6) -> TyreTerms {
        let d = &self.d;
        let r = self.params.wheel.dynamic_radius_m;
        let (fr, dfr_dw, dfr_dv, slip_rear) = self.tyre_force(v[REAR], v[BODY], d.fz_rear_n);
        let (ff, dff_dw, dff_dv, slip_front) = self.tyre_force(v[FRONT], v[BODY], d.fz_front_n);
        // Rolling resistance: a moment f F_z r_d at each axle, opposing rotation.
        let f_roll = self.params.tyre.rolling_resistance_coefficient;
        let roll = |wi: usize, fz: f64| {
            let (th, _) = tanh_and_over_x(v[wi] * d.rolling_sharpness);
            let m = f_roll * fz * r;
            Lin { g: Dir::unit(wi), f0: -m * th, df: -m * d.rolling_sharpness * (1.0 - th * th) }
        };
        TyreTerms {
            forces: [(REAR, fr, dfr_dw, dfr_dv), (FRONT, ff, dff_dw, dff_dv)],
            roll_rear: roll(REAR, d.fz_rear_n),
            roll_front: roll(FRONT, d.fz_front_n),
            slip_rear,
            slip_front,
            radius_m: r,
        }
    }
}

#[cfg(test)]
mod tests {
    /// `sincos` gives `sin`'s and `cos`'s bits (one argument reduction for
    /// both), over the tyre angle's range (|C·atan(φ)| < C·π/2, C up to 2)
    /// and beyond: signed zeros, the small-angle shortcuts, every octant.
    #[test]
    fn sincos_is_sin_and_cos_bit_for_bit() {
        let mut xs = vec![
            0.0,
            -0.0,
            1e-300,
            1e-9,
            1.4e-8,
            1.5e-8,
            0.785,
            0.786,
            2.356,
            2.357,
            core::f64::consts::PI,
            3.15,
            1e3,
            1e9,
        ];
        let n = 200_000;
        xs.extend((0..=n).map(|k| -3.5 + 7.0 * k as f64 / n as f64));
        for x in xs {
            for x in [x, -x] {
                let (s, c) = libm::sincos(x);
                assert_eq!((s.to_bits(), c.to_bits()), (libm::sin(x).to_bits(), libm::cos(x).to_bits()), "x = {x:e}");
            }
        }
    }
}
