//! The linear system one step solves, `(M − dt·J) Δv = dt·Q(v)`, and the
//! linearised element every physical element contributes to it.
use nalgebra::{SMatrix, SVector};

use super::{DOF, StepError};

/// A vector over the degrees of freedom.
pub(super) type Vec6 = SVector<f64, DOF>;
/// A matrix over the degrees of freedom.
pub(super) type Mat6 = SMatrix<f64, DOF, DOF>;

/// The direction of one degree of freedom.
pub(super) fn unit(i: usize) -> Vec6 {
    let mut g = Vec6::zeros();
    g[i] = 1.0;
    g
}

/// A linear element along one direction `g`: force `f0 + df·(gᵀΔv)`.
#[derive(Clone, Copy)]
pub(super) struct Lin {
    pub g: Vec6,
    pub f0: f64,
    pub df: f64,
}

impl Lin {
    /// The force applied over the step (at the solved Δv).
    pub fn applied(&self, dv: &Vec6) -> f64 {
        self.f0 + self.df * self.g.dot(dv)
    }

    /// The work the element did over the step: its applied force times the
    /// midpoint velocity of the point it acts on.
    pub fn work_j(&self, dv: &Vec6, vm: &Vec6, dt_s: f64) -> f64 {
        self.applied(dv) * self.g.dot(vm) * dt_s
    }
}

/// Forces Q and their Jacobian J, assembled element by element.
pub(super) struct System {
    pub q: Vec6,
    pub jac: Mat6,
}

impl System {
    /// Nothing assembled yet.
    pub fn new() -> Self {
        System { q: Vec6::zeros(), jac: Mat6::zeros() }
    }

    /// Adds an element's force and (weighted) stiffness: weight 1 is
    /// linearly implicit Euler, ½ the midpoint rule.
    ///
    /// An element acts along one to three degrees of freedom: only those
    /// entries of `g gᵀ` are added (the same products in the same order as
    /// the dense `q += g f0; J += g gᵀ (df w)`, so the same bits: the
    /// skipped terms are zeros, and adding a zero leaves an entry as it is).
    pub fn add(&mut self, l: &Lin, weight: f64) {
        let s = l.df * weight;
        let mut nz = [0usize; DOF];
        let mut n = 0;
        for (i, gi) in l.g.iter().enumerate() {
            if *gi != 0.0 {
                nz[n] = i;
                n += 1;
            }
        }
        for &i in &nz[..n] {
            self.q[i] += l.g[i] * l.f0;
            for &j in &nz[..n] {
                self.jac[(i, j)] += l.g[i] * l.g[j] * s;
            }
        }
    }

    /// Solves `(M − dt J) Δv = dt Q` for Δv.
    pub fn solve(&self, mass: &Mat6, dt_s: f64) -> Result<Vec6, StepError> {
        let a = mass - self.jac * dt_s;
        let rhs = self.q * dt_s;
        a.lu().solve(&rhs).ok_or(StepError::Singular)
    }
}
