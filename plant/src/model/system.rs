//! The linear system one step solves, `(M − dt·J) Δv = dt·Q(v)`, and the
//! linearised element every physical element contributes to it.
//!
//! Every element acts along one or two degrees of freedom, so its
//! direction is kept sparse ([`Dir`]), and the pairs it couples are
//! neighbours in one chain of the driveline ([`CHAIN`]): the system is
//! tridiagonal there, assembled into its band and solved on it. Assembly
//! is the dense arithmetic's, operation for operation and in the same
//! order (the terms skipped are products with a zero, and adding one of
//! those leaves a sum as it is): `dot`, `g gᵀ` and the sums give nalgebra's
//! bits. The solve is the band's own elimination, which agrees with the
//! dense LU to rounding, not bit for bit; the tests below hold both against
//! nalgebra on random systems.
use nalgebra::{SMatrix, SVector};

use super::{BODY, CARRIER, DOF, ENGINE, FRONT, REAR, RING, StepError};

/// A vector over the degrees of freedom.
pub(super) type Vec6 = SVector<f64, DOF>;
/// A matrix over the degrees of freedom.
pub(super) type Mat6 = SMatrix<f64, DOF, DOF>;

/// The direction an element acts along: one degree of freedom, or two with
/// their coefficients, in increasing index order (the order a dense dot
/// product sums them in).
#[derive(Clone, Copy, Debug)]
pub(super) struct Dir {
    i: usize,
    a: f64,
    /// The second degree of freedom, if any, and its coefficient.
    j: Option<(usize, f64)>,
}

impl Dir {
    /// Along degree of freedom `i` alone.
    pub const fn unit(i: usize) -> Dir {
        Dir { i, a: 1.0, j: None }
    }

    /// `a` along `i` and `b` along `j` (`i ≠ j`, in either order).
    pub const fn pair(i: usize, a: f64, j: usize, b: f64) -> Dir {
        if i < j { Dir { i, a, j: Some((j, b)) } } else { Dir { i: j, a: b, j: Some((i, a)) } }
    }

    /// `gᵀ v`, summed as a dense dot product sums it (from +0, in index
    /// order).
    #[inline]
    pub fn dot(&self, v: &Vec6) -> f64 {
        let first = 0.0 + self.a * v[self.i];
        match self.j {
            Some((j, b)) => first + b * v[j],
            None => first,
        }
    }

    /// The dense vector.
    #[cfg(test)]
    pub fn dense(&self) -> Vec6 {
        let mut g = Vec6::zeros();
        g[self.i] = self.a;
        if let Some((j, b)) = self.j {
            g[j] = b;
        }
        g
    }
}

/// A linear element along one direction `g`: force `f0 + df·(gᵀΔv)`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Lin {
    pub g: Dir,
    pub f0: f64,
    pub df: f64,
}

impl Lin {
    /// The force applied over the step (at the solved Δv).
    #[inline]
    pub fn applied(&self, dv: &Vec6) -> f64 {
        self.f0 + self.df * self.g.dot(dv)
    }

    /// The work the element did over the step: its applied force times the
    /// midpoint velocity of the point it acts on.
    #[inline]
    pub fn work_j(&self, dv: &Vec6, vm: &Vec6, dt_s: f64) -> f64 {
        self.applied(dv) * self.g.dot(vm) * dt_s
    }
}

/// The degrees of freedom in the order the elements chain them: engine –
/// carrier (converter, lock-up clutch), carrier – ring (the sun, eq. 7),
/// ring – rear wheels (propeller shaft), rear wheels – body – front wheels
/// (tyres). Every element couples neighbours in this chain, so
/// `M − dt·J` is tridiagonal in it.
pub(super) const CHAIN: [usize; DOF] = [ENGINE, CARRIER, RING, REAR, BODY, FRONT];

/// Each degree of freedom's place in [`CHAIN`].
const PLACE: [usize; DOF] = {
    let mut place = [0; DOF];
    let mut k = 0;
    while k < DOF {
        place[CHAIN[k]] = k;
        k += 1;
    }
    place
};

/// A tridiagonal matrix over [`CHAIN`]'s places: `diag[k]` at (k, k),
/// `upper[k]` at (k, k + 1), `lower[k]` at (k + 1, k).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(super) struct Band {
    pub diag: [f64; DOF],
    pub upper: [f64; DOF - 1],
    pub lower: [f64; DOF - 1],
}

/// Whether (`row`, `column`) is on the band: the same place in [`CHAIN`]
/// or neighbours.
const fn in_band(row: usize, column: usize) -> bool {
    PLACE[row].abs_diff(PLACE[column]) <= 1
}

impl Band {
    /// The band of a matrix over the degrees of freedom (`m[row][column]`),
    /// or `None` if it has an entry outside the band.
    #[inline]
    pub fn of(m: &[[f64; DOF]; DOF]) -> Option<Band> {
        for (r, row) in m.iter().enumerate() {
            for (c, x) in row.iter().enumerate() {
                if !in_band(r, c) && *x != 0.0 {
                    return None;
                }
            }
        }
        Some(Band::of_banded(m))
    }

    /// The band of a matrix with nothing outside it.
    #[inline(always)]
    fn of_banded(m: &[[f64; DOF]; DOF]) -> Band {
        Band {
            diag: CHAIN.map(|i| m[i][i]),
            upper: core::array::from_fn(|k| m[CHAIN[k]][CHAIN[k + 1]]),
            lower: core::array::from_fn(|k| m[CHAIN[k + 1]][CHAIN[k]]),
        }
    }

    /// The dense matrix over the degrees of freedom.
    #[cfg(test)]
    pub fn dense(&self) -> Mat6 {
        let mut m = Mat6::zeros();
        for k in 0..DOF {
            m[(CHAIN[k], CHAIN[k])] = self.diag[k];
        }
        for k in 0..DOF - 1 {
            m[(CHAIN[k], CHAIN[k + 1])] = self.upper[k];
            m[(CHAIN[k + 1], CHAIN[k])] = self.lower[k];
        }
        m
    }
}

/// Forces Q and their Jacobian J, assembled element by element.
pub(super) struct System {
    pub q: [f64; DOF],
    /// `jac[row][column]`: ∂Q_row/∂v_column, on [`CHAIN`]'s band (an
    /// element coupling two degrees of freedom that are not neighbours
    /// there would break the solve: debug builds, which every test runs,
    /// stop at it).
    pub jac: [[f64; DOF]; DOF],
}

impl System {
    /// Nothing assembled yet.
    pub fn new() -> Self {
        System { q: [0.0; DOF], jac: [[0.0; DOF]; DOF] }
    }

    /// Adds an element's force and (weighted) stiffness: weight 1 is
    /// linearly implicit Euler, ½ the midpoint rule. The same products in
    /// the same order as the dense `q += g f0; J += g gᵀ (df w)`.
    #[inline]
    pub fn add(&mut self, l: &Lin, weight: f64) {
        let s = l.df * weight;
        let Dir { i, a, j } = l.g;
        // Each entry gets one product, so the order among entries is free.
        self.q[i] += a * l.f0;
        self.jac[i][i] += a * a * s;
        if let Some((j, b)) = j {
            debug_assert!(in_band(i, j), "degrees of freedom {i} and {j} are not neighbours in the chain");
            self.jac[i][j] += a * b * s;
            self.q[j] += b * l.f0;
            self.jac[j][i] += b * a * s;
            self.jac[j][j] += b * b * s;
        }
    }

    /// Solves `(M − dt J) Δv = dt Q` for Δv: Gaussian elimination with
    /// partial pivoting on the band (LAPACK's `gtsv` scheme: a row
    /// interchange fills one more superdiagonal), down [`CHAIN`]. Its
    /// arithmetic is not the dense LU's, so Δv agrees with it to rounding
    /// (the tests below hold it to nalgebra's LU), not bit for bit.
    pub fn solve(&self, mass: &Band, dt_s: f64) -> Result<Vec6, StepError> {
        debug_assert!(Band::of(&self.jac).is_some(), "the Jacobian has an entry off the chain's band");
        let jac = Band::of_banded(&self.jac);
        let mut d: [f64; DOF] = core::array::from_fn(|k| mass.diag[k] - jac.diag[k] * dt_s);
        let mut du: [f64; DOF - 1] = core::array::from_fn(|k| mass.upper[k] - jac.upper[k] * dt_s);
        let mut dl: [f64; DOF - 1] = core::array::from_fn(|k| mass.lower[k] - jac.lower[k] * dt_s);
        let mut b = CHAIN.map(|i| self.q[i] * dt_s);
        if !gtsv(&mut dl, &mut d, &mut du, &mut b) {
            return Err(StepError::Singular);
        }
        let mut dv = Vec6::zeros();
        for (k, x) in b.into_iter().enumerate() {
            dv[CHAIN[k]] = x;
        }
        Ok(dv)
    }
}

/// Solves the tridiagonal system (`dl` below, `d` on, `du` above the
/// diagonal) for `b` in place, with partial pivoting between neighbouring
/// rows; `dl` ends up holding the second superdiagonal the interchanges
/// fill. False if a pivot is zero (singular).
///
/// Each pivot's reciprocal is taken once, as the elimination reaches it,
/// and both passes multiply by it: the back substitution is then a chain of
/// multiplications, not of divisions (each waits on the row below it, and a
/// division's latency is several multiplications': this chain was the
/// step's longest). The result differs from dividing by at most rounding.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn gtsv(dl: &mut [f64; DOF - 1], d: &mut [f64; DOF], du: &mut [f64; DOF - 1], b: &mut [f64; DOF]) -> bool {
    let mut inv = [0.0; DOF];
    for k in 0..DOF - 1 {
        if libm::fabs(d[k]) >= libm::fabs(dl[k]) {
            // no interchange (a zero pivot with a zero below is singular)
            if d[k] == 0.0 {
                return false;
            }
            inv[k] = 1.0 / d[k];
            let l = dl[k] * inv[k];
            d[k + 1] -= l * du[k];
            b[k + 1] -= l * b[k];
            if k + 1 < DOF - 1 {
                dl[k] = 0.0;
            }
        } else {
            // interchange rows k and k + 1
            inv[k] = 1.0 / dl[k];
            let l = d[k] * inv[k];
            d[k] = dl[k];
            let next = d[k + 1];
            d[k + 1] = du[k] - l * next;
            if k + 1 < DOF - 1 {
                dl[k] = du[k + 1];
                du[k + 1] = -l * dl[k];
            }
            du[k] = next;
            let bk = b[k];
            b[k] = b[k + 1];
            b[k + 1] = bk - l * b[k + 1];
        }
    }
    if d[DOF - 1] == 0.0 {
        return false;
    }
    inv[DOF - 1] = 1.0 / d[DOF - 1];
    // each row scaled by its pivot's reciprocal first (none of it waits on
    // the row below), so that the chain from row to row is one product and
    // one difference
    let scaled = |k: usize, x: f64| x * inv[k];
    b[DOF - 1] = scaled(DOF - 1, b[DOF - 1]);
    b[DOF - 2] = scaled(DOF - 2, b[DOF - 2]) - scaled(DOF - 2, du[DOF - 2]) * b[DOF - 1];
    for k in (0..DOF - 2).rev() {
        let ahead = scaled(k, b[k]) - scaled(k, dl[k]) * b[k + 2];
        b[k] = ahead - scaled(k, du[k]) * b[k + 1];
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The dense solve the band one replaces.
    fn dense_solve(sys: &System, mass: &Mat6, dt_s: f64) -> Option<Vec6> {
        let jac = Mat6::from_fn(|r, c| sys.jac[r][c]);
        let a = mass - jac * dt_s;
        let rhs = Vec6::from(sys.q) * dt_s;
        a.lu().solve(&rhs)
    }

    fn any_f64() -> impl Strategy<Value = f64> {
        prop_oneof![-1e6..1e6f64, -1.0..1.0f64, Just(0.0), Just(-0.0)]
    }

    /// `m` with the entries off [`CHAIN`]'s band set to zero.
    fn banded(m: [[f64; DOF]; DOF]) -> [[f64; DOF]; DOF] {
        core::array::from_fn(|r| core::array::from_fn(|c| if in_band(r, c) { m[r][c] } else { 0.0 }))
    }

    /// A mass matrix of the plant's shape: positive diagonal, couplings
    /// between neighbours in the chain.
    fn mass() -> Band {
        let m = Mat6::from_fn(|r, c| {
            if r == c {
                1.0 + r as f64
            } else if in_band(r, c) {
                0.25
            } else {
                0.0
            }
        });
        Band::of(&m.transpose().into()).expect("in the band")
    }

    fn norm_inf(v: &Vec6) -> f64 {
        v.iter().fold(0.0, |a, x| a.max(x.abs()))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// The band solve is backward stable, as the dense LU is: Δv solves
        /// a system within rounding of the one given, pivoting included
        /// (random entries from 1e-6 to 1e6 and zeros make interchanges).
        /// The bound holds however ill-conditioned the system.
        #[test]
        fn the_band_solve_leaves_a_residual_of_rounding(
            m in proptest::array::uniform6(proptest::array::uniform6(any_f64())),
            q in proptest::array::uniform6(any_f64()),
            dt_s in 1e-5..1.0f64,
        ) {
            let sys = System { q, jac: banded(m) };
            let mass = mass();
            let Ok(dv) = sys.solve(&mass, dt_s) else {
                // refused: the dense LU finds it singular too, or its
                // pivots are within rounding of zero
                let a = mass.dense() - Mat6::from_fn(|r, c| sys.jac[r][c]) * dt_s;
                prop_assert!(a.lu().solve(&(Vec6::from(q) * dt_s)).is_none_or(|x| !x.iter().all(|x| x.is_finite())) || a.determinant().abs() < 1e-300);
                return Ok(());
            };
            let a = mass.dense() - Mat6::from_fn(|r, c| sys.jac[r][c]) * dt_s;
            let b = Vec6::from(q) * dt_s;
            let a_norm = a.row_iter().map(|r| r.iter().map(|x| x.abs()).sum::<f64>()).fold(0.0, f64::max);
            let residual = norm_inf(&(a * dv - b));
            let bound = 64.0 * f64::EPSILON * (a_norm * norm_inf(&dv) + norm_inf(&b));
            prop_assert!(residual <= bound, "residual {residual:e} > {bound:e}");
        }

        /// On diagonally dominant systems (well conditioned, as the plant's
        /// `M − dt·J` is at its step) the band solve and nalgebra's dense
        /// LU agree to rounding.
        #[test]
        fn the_band_solve_is_nalgebras_lu_to_rounding(
            m in proptest::array::uniform6(proptest::array::uniform6(-1.0..1.0f64)),
            q in proptest::array::uniform6(any_f64()),
            dt_s in 1e-5..1.0f64,
        ) {
            // J's diagonal negative and larger than its row: M − dt J dominant
            let jac: [[f64; DOF]; DOF] = core::array::from_fn(|r| core::array::from_fn(|c| if r == c { -3.0 - m[r][c].abs() } else { m[r][c] }));
            let sys = System { q, jac: banded(jac) };
            let mass = mass();
            let want = dense_solve(&sys, &mass.dense(), dt_s).expect("dominant: regular");
            let got = sys.solve(&mass, dt_s).expect("dominant: regular");
            prop_assert!(norm_inf(&(got - want)) <= 1e-14 * norm_inf(&want), "{got:?} against {want:?}");
        }

        /// Sparse dot products and assembly give the dense ones' bits.
        #[test]
        fn sparse_elements_are_the_dense_ones(
            (i, j) in (0..DOF, 0..DOF).prop_filter("neighbours in the chain", |(i, j)| i != j && in_band(*i, *j)),
            a in any_f64(), b in any_f64(), f0 in any_f64(), df in any_f64(), w in any_f64(),
            v in proptest::array::uniform6(any_f64()),
        ) {
            let v = Vec6::from(v);
            for g in [Dir::unit(i), Dir::pair(i, a, j, b)] {
                prop_assert_eq!(g.dot(&v).to_bits(), g.dense().dot(&v).to_bits());
                let mut sys = System::new();
                sys.add(&Lin { g, f0: 1.5, df: -2.0 }, 1.0);
                sys.add(&Lin { g, f0, df }, w);
                let gd = g.dense();
                let mut q = Vec6::zeros();
                let mut jac = Mat6::zeros();
                for (f0, df, w) in [(1.5, -2.0, 1.0), (f0, df, w)] {
                    q += gd * f0;
                    jac += gd * gd.transpose() * (df * w);
                }
                for r in 0..DOF {
                    prop_assert_eq!(sys.q[r].to_bits(), q[r].to_bits());
                    for c in 0..DOF {
                        prop_assert_eq!(sys.jac[r][c].to_bits(), jac[(r, c)].to_bits());
                    }
                }
            }
        }
    }

    #[test]
    fn a_singular_system_is_refused() {
        let sys = System::new();
        assert!(matches!(sys.solve(&Band::default(), 1e-3), Err(StepError::Singular)));
        // one degree of freedom with neither mass nor coupling, mid-chain
        let mut m = mass();
        m.diag[3] = 0.0;
        m.upper[2] = 0.0;
        m.upper[3] = 0.0;
        m.lower[2] = 0.0;
        m.lower[3] = 0.0;
        assert!(matches!(sys.solve(&m, 1e-3), Err(StepError::Singular)));
    }

    #[test]
    fn the_band_takes_only_a_banded_matrix() {
        let dense = mass().dense();
        assert_eq!(Band::of(&dense.transpose().into()), Some(mass()));
        let mut off = dense;
        off[(ENGINE, RING)] = 1.0; // not neighbours in the chain
        assert_eq!(Band::of(&off.transpose().into()), None);
    }
}
