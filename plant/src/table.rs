//! Look-up tables with linear interpolation, clamped at the ends (as the
//! paper's Simulink look-up blocks are set up).
use heapless::Vec;
use serde::{Deserialize, Serialize};

/// Most breakpoints an axis may have.
pub const AXIS_CAPACITY: usize = 32;
/// An axis or a row of values.
pub type Axis = Vec<f64, AXIS_CAPACITY>;
/// Rows of a 2-D table.
pub type Rows = Vec<Axis, AXIS_CAPACITY>;

/// Index `i` and weight `w` such that x lies between `axis[i]` and
/// `axis[i + 1]` at fraction `w` (clamped to the ends).
#[inline]
fn locate(axis: &[f64], x: f64) -> (usize, f64) {
    let n = axis.len();
    if n < 2 || x <= axis[0] {
        return (0, 0.0);
    }
    if x >= axis[n - 1] {
        return (n - 2, 1.0);
    }
    // Axes are short: a linear scan beats a binary search here.
    let mut i = 0;
    while i + 2 < n && x > axis[i + 1] {
        i += 1;
    }
    let w = (x - axis[i]) / (axis[i + 1] - axis[i]);
    (i, w)
}

/// y(x) over a strictly increasing axis.
pub fn interp1(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    Located::on(xs, x).value(ys)
}

/// Where x lies on an axis: found once, read from every table over that
/// axis (the same bits as [`interp1`] on each).
#[derive(Clone, Copy, Debug)]
pub struct Located {
    i: usize,
    w: f64,
    single: bool,
}

impl Located {
    /// Locates `x` on `xs`.
    #[inline]
    pub fn on(xs: &[f64], x: f64) -> Located {
        if xs.len() == 1 {
            return Located { i: 0, w: 0.0, single: true };
        }
        let (i, w) = locate(xs, x);
        Located { i, w, single: false }
    }

    /// The value of the table `ys` (over the located axis) at x.
    #[inline]
    pub fn value(&self, ys: &[f64]) -> f64 {
        if self.single {
            return ys[0];
        }
        let i = self.i;
        ys[i] + self.w * (ys[i + 1] - ys[i])
    }
}

/// z(x, y): `rows[j][i]` is the value at `ys[j]`, `xs[i]`.
pub fn interp2(xs: &[f64], ys: &[f64], rows: &[Axis], x: f64, y: f64) -> f64 {
    let (j, wy) = locate(ys, y);
    // x located once for both rows (interp1's arithmetic, the same bits)
    let single = xs.len() == 1;
    let (i, w) = if single { (0, 0.0) } else { locate(xs, x) };
    let along = |r: &[f64]| if single { r[0] } else { r[i] + w * (r[i + 1] - r[i]) };
    let a = along(&rows[j]);
    if ys.len() == 1 {
        return a;
    }
    let b = along(&rows[j + 1]);
    a + wy * (b - a)
}

/// Why a table is not usable.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TableError {
    /// No breakpoints.
    Empty,
    /// Breakpoint `index` is not greater than the one before.
    NotIncreasing {
        /// Position in the axis.
        index: usize,
    },
    /// A value is NaN or infinite.
    NotFinite {
        /// Position (row-major for 2-D tables).
        index: usize,
    },
    /// Rows or columns do not match the axes.
    Shape {
        /// Expected length.
        expected: usize,
        /// Found length.
        found: usize,
    },
}

/// Checks that an axis is finite and strictly increasing.
pub fn check_axis(axis: &[f64]) -> Result<(), TableError> {
    if axis.is_empty() {
        return Err(TableError::Empty);
    }
    check_finite(axis, 0)?;
    for i in 1..axis.len() {
        if axis[i] <= axis[i - 1] {
            return Err(TableError::NotIncreasing { index: i });
        }
    }
    Ok(())
}

/// Checks that every value is finite.
pub fn check_finite(values: &[f64], base: usize) -> Result<(), TableError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(i) => Err(TableError::NotFinite { index: base + i }),
        None => Ok(()),
    }
}

/// A 1-D table y(x).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
pub struct Table1 {
    /// Breakpoints.
    pub x: Axis,
    /// Values.
    pub y: Axis,
}

/// Checks a 1-D table given as two axes.
pub fn check_1d(xs: &[f64], ys: &[f64]) -> Result<(), TableError> {
    check_axis(xs)?;
    if ys.len() != xs.len() {
        return Err(TableError::Shape { expected: xs.len(), found: ys.len() });
    }
    check_finite(ys, 0)
}

/// Checks a 2-D table: `rows.len() == ys.len()`, each row as long as `xs`.
pub fn check_2d(xs: &[f64], ys: &[f64], rows: &[Axis]) -> Result<(), TableError> {
    check_axis(xs)?;
    check_axis(ys)?;
    if rows.len() != ys.len() {
        return Err(TableError::Shape { expected: ys.len(), found: rows.len() });
    }
    for (j, r) in rows.iter().enumerate() {
        if r.len() != xs.len() {
            return Err(TableError::Shape { expected: xs.len(), found: r.len() });
        }
        check_finite(r, j * xs.len())?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_clamps() {
        let xs = [0.0, 1.0, 3.0];
        let ys = [0.0, 10.0, 30.0];
        assert_eq!(interp1(&xs, &ys, 0.5), 5.0);
        assert_eq!(interp1(&xs, &ys, 2.0), 20.0);
        assert_eq!(interp1(&xs, &ys, -5.0), 0.0);
        assert_eq!(interp1(&xs, &ys, 9.0), 30.0);
    }

    #[test]
    fn two_d() {
        let xs = [0.0, 10.0];
        let ys = [0.0, 1.0];
        let mut rows = Rows::new();
        rows.push(Axis::from_slice(&[0.0, 10.0]).unwrap()).unwrap();
        rows.push(Axis::from_slice(&[100.0, 110.0]).unwrap()).unwrap();
        assert_eq!(interp2(&xs, &ys, &rows, 5.0, 0.5), 55.0);
    }

    #[test]
    fn refuses_bad_axes() {
        assert_eq!(check_axis(&[0.0, 1.0, 1.0]), Err(TableError::NotIncreasing { index: 2 }));
        assert_eq!(check_axis(&[0.0, f64::NAN]), Err(TableError::NotFinite { index: 1 }));
        assert_eq!(check_1d(&[0.0, 1.0], &[1.0]), Err(TableError::Shape { expected: 2, found: 1 }));
    }
}
