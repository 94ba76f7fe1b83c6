//! The linear system one step solves, `(M − dt·J) Δv = dt·Q(v)`, and the
//! linearised element every physical element contributes to it.
//!
//! Every element acts along one to three degrees of freedom, so its
//! direction is kept sparse ([`Dir`]) and the system is assembled and
//! solved on plain arrays. The arithmetic is the dense one's, operation for
//! operation and in the same order (the terms skipped are products with a
//! zero, and adding one of those leaves a sum as it is), so a step gives the
//! same bits as nalgebra's dense `dot`, `g gᵀ` and LU did; the tests below
//! hold this against nalgebra on random systems.
use nalgebra::{SMatrix, SVector};

use super::{DOF, StepError};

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

/// Forces Q and their Jacobian J, assembled element by element.
pub(super) struct System {
    pub q: [f64; DOF],
    /// `jac[row][column]`.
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
            self.jac[i][j] += a * b * s;
            self.q[j] += b * l.f0;
            self.jac[j][i] += b * a * s;
            self.jac[j][j] += b * b * s;
        }
    }

    /// Solves `(M − dt J) Δv = dt Q` for Δv.
    pub fn solve(&self, mass: &Mat6, dt_s: f64) -> Result<Vec6, StepError> {
        let mut a = [[0.0; DOF]; DOF];
        for (r, row) in a.iter_mut().enumerate() {
            for (c, x) in row.iter_mut().enumerate() {
                *x = mass[(r, c)] - self.jac[r][c] * dt_s;
            }
        }
        let mut b = self.q.map(|q| q * dt_s);
        if lu_solve(&mut a, &mut b) { Ok(Vec6::from(b)) } else { Err(StepError::Singular) }
    }
}

/// Solves `a x = b` in place (`b` becomes `x`) by Gaussian elimination with
/// partial pivoting: nalgebra's `LU::new` then `LU::solve`, operation for
/// operation (the pivot is the first largest |a|; a zero pivot makes the
/// matrix singular), on a fixed-size array. The forward substitution runs
/// beside the elimination, which gives every `b[r]` the same updates in the
/// same order as solving with L afterwards. Returns false if singular.
fn lu_solve(a: &mut [[f64; DOF]; DOF], b: &mut [f64; DOF]) -> bool {
    // One column at a time, each a constant: the loops inside unroll.
    eliminate::<0>(a, b)
        && eliminate::<1>(a, b)
        && eliminate::<2>(a, b)
        && eliminate::<3>(a, b)
        && eliminate::<4>(a, b)
        && eliminate::<5>(a, b)
        && {
            back_substitute::<5>(a, b);
            back_substitute::<4>(a, b);
            back_substitute::<3>(a, b);
            back_substitute::<2>(a, b);
            back_substitute::<1>(a, b);
            back_substitute::<0>(a, b);
            true
        }
}

/// Column `I` of the elimination, with its pivot; false for a zero pivot.
// Indices, as the algorithm is written, with constant bounds that unroll.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn eliminate<const I: usize>(a: &mut [[f64; DOF]; DOF], b: &mut [f64; DOF]) -> bool {
    let mut piv = I;
    let mut max = libm::fabs(a[I][I]);
    for r in I + 1..DOF {
        let x = libm::fabs(a[r][I]);
        if x > max {
            max = x;
            piv = r;
        }
    }
    let diag = a[piv][I];
    if diag == 0.0 {
        return false;
    }
    if piv != I {
        a.swap(I, piv);
        b.swap(I, piv);
    }
    let inv_diag = 1.0 / diag;
    let pivot_row = a[I];
    for r in I + 1..DOF {
        let l = a[r][I] * inv_diag;
        a[r][I] = l;
        for k in I + 1..DOF {
            a[r][k] -= pivot_row[k] * l;
        }
        b[r] -= b[I] * l;
    }
    true
}

/// Row `I` of the back substitution with U.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn back_substitute<const I: usize>(a: &[[f64; DOF]; DOF], b: &mut [f64; DOF]) {
    let coeff = b[I] / a[I][I];
    b[I] = coeff;
    for r in 0..I {
        b[r] -= coeff * a[r][I];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The dense arithmetic the sparse one replaces.
    fn dense_solve(sys: &System, mass: &Mat6, dt_s: f64) -> Option<Vec6> {
        let jac = Mat6::from_fn(|r, c| sys.jac[r][c]);
        let a = mass - jac * dt_s;
        let rhs = Vec6::from(sys.q) * dt_s;
        a.lu().solve(&rhs)
    }

    fn bits(v: &Vec6) -> [u64; DOF] {
        core::array::from_fn(|i| v[i].to_bits())
    }

    fn any_f64() -> impl Strategy<Value = f64> {
        prop_oneof![-1e6..1e6f64, -1.0..1.0f64, Just(0.0), Just(-0.0)]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        /// The array LU gives nalgebra's LU's bits, pivoting included.
        #[test]
        fn the_solve_is_nalgebras_bit_for_bit(
            m in proptest::array::uniform6(proptest::array::uniform6(any_f64())),
            q in proptest::array::uniform6(any_f64()),
            dt_s in 1e-5..1.0f64,
        ) {
            let sys = System { q, jac: m };
            let mass = Mat6::from_fn(|r, c| if r == c { 1.0 + r as f64 } else if r + c == 3 { 0.25 } else { 0.0 });
            let want = dense_solve(&sys, &mass, dt_s);
            let got = sys.solve(&mass, dt_s);
            match want {
                Some(w) => prop_assert_eq!(bits(&got.expect("solves")), bits(&w)),
                None => prop_assert!(got.is_err()),
            }
        }

        /// Sparse dot products and assembly give the dense ones' bits.
        #[test]
        fn sparse_elements_are_the_dense_ones(
            (i, j) in (0..DOF, 0..DOF).prop_filter("two indices", |(i, j)| i != j),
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
        assert!(matches!(sys.solve(&Mat6::zeros(), 1e-3), Err(StepError::Singular)));
    }
}
