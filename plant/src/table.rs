//! Look-up tables with linear interpolation, clamped at the ends (as the
//! paper's Simulink look-up blocks are set up).
use core::cell::Cell;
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

/// Where the last look-up on an axis landed: the next one starts its
/// search there. A step's look-ups move little from one step to the next,
/// so the segment is nearly always the same or a neighbour.
///
/// A hint changes where the search starts, never what it finds: x lies in
/// exactly one segment `axis[i] < x <= axis[i + 1]`, so [`locate_near`]
/// returns the index and weight (the same bits) that [`locate`]'s scan
/// from the start does.
#[derive(Clone, Debug, Default)]
pub struct Hint(Cell<u8>);

/// As [`locate`], starting from `hint` and leaving the found index there.
#[inline]
fn locate_near(axis: &[f64], x: f64, hint: &Hint) -> (usize, f64) {
    let n = axis.len();
    if n < 2 || x <= axis[0] {
        return (0, 0.0);
    }
    if x >= axis[n - 1] {
        return (n - 2, 1.0);
    }
    // axis[0] < x < axis[n - 1] (or x is NaN, and so is the weight)
    let mut i = usize::from(hint.0.get()).min(n - 2);
    if x <= axis[i + 1] {
        while i > 0 && x <= axis[i] {
            i -= 1;
        }
    } else {
        while i + 2 < n && x > axis[i + 1] {
            i += 1;
        }
    }
    // AXIS_CAPACITY (32) fits in a u8
    hint.0.set(i as u8);
    let w = (x - axis[i]) / (axis[i + 1] - axis[i]);
    (i, w)
}

/// A [`Hint`] that also keeps its last look-up, for an axis looked up at
/// the same x many times running: the engine map's throttle, while the
/// governor rests, is the same from one step to the next until the pedal
/// moves (and the fuel-cut limiter's second look-up is at throttle 0).
///
/// The same x (bit for bit) again returns what the search returned,
/// without searching; that is what a search from the hint it left would
/// find (the same bits, NaN included: it starts and stays there). A memo
/// serves one axis for its life. Nothing is kept for an x at or beyond
/// the axis's ends (they return before the memo is read).
#[derive(Clone, Debug)]
pub struct Memo {
    hint: Hint,
    x_bits: Cell<u64>,
    w: Cell<f64>,
}

impl Default for Memo {
    /// Nothing kept: +∞ never reaches the memo (it is at or beyond the end).
    fn default() -> Self {
        Memo { hint: Hint::default(), x_bits: Cell::new(f64::INFINITY.to_bits()), w: Cell::new(0.0) }
    }
}

/// As [`locate_near`], returning the last look-up's result for the same x.
#[inline]
fn locate_memo(axis: &[f64], x: f64, memo: &Memo) -> (usize, f64) {
    let n = axis.len();
    if n < 2 || x <= axis[0] {
        return (0, 0.0);
    }
    if x >= axis[n - 1] {
        return (n - 2, 1.0);
    }
    if x.to_bits() == memo.x_bits.get() {
        return (usize::from(memo.hint.0.get()), memo.w.get());
    }
    let (i, w) = locate_near(axis, x, &memo.hint);
    memo.x_bits.set(x.to_bits());
    memo.w.set(w);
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
    /// x strictly between the axis's ends (not clamped): the table has a
    /// slope there.
    inside: bool,
}

impl Located {
    /// Locates `x` on `xs`.
    #[inline]
    pub fn on(xs: &[f64], x: f64) -> Located {
        if xs.len() == 1 {
            return Located { i: 0, w: 0.0, single: true, inside: false };
        }
        let (i, w) = locate(xs, x);
        Located { i, w, single: false, inside: inside(xs, x) }
    }

    /// Locates `x` on `xs`, starting from `hint` (the same result as
    /// [`Located::on`]).
    #[inline]
    pub fn near(xs: &[f64], x: f64, hint: &Hint) -> Located {
        if xs.len() == 1 {
            return Located { i: 0, w: 0.0, single: true, inside: false };
        }
        let (i, w) = locate_near(xs, x, hint);
        Located { i, w, single: false, inside: inside(xs, x) }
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

    /// dy/dx of the table `ys` over the located axis `xs` at x: the slope
    /// of the segment x lies in, zero where x is clamped (at or beyond an
    /// end, or a single breakpoint), as the value is flat there.
    #[inline]
    pub fn slope(&self, xs: &[f64], ys: &[f64]) -> f64 {
        if !self.inside {
            return 0.0;
        }
        let i = self.i;
        (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i])
    }
}

/// Whether x lies strictly between the ends of an axis of two or more
/// breakpoints: where a table over it is not clamped (false for NaN).
#[inline]
fn inside(axis: &[f64], x: f64) -> bool {
    axis.len() >= 2 && x > axis[0] && x < axis[axis.len() - 1]
}

/// z(x, y): `rows[j][i]` is the value at `ys[j]`, `xs[i]`.
pub fn interp2(xs: &[f64], ys: &[f64], rows: &[Axis], x: f64, y: f64) -> f64 {
    let (j, wy) = locate(ys, y);
    // x located once for both rows (interp1's arithmetic, the same bits)
    let (i, w) = if xs.len() == 1 { (0, 0.0) } else { locate(xs, x) };
    bilinear(xs.len() == 1, ys.len() == 1, rows, (i, w), (j, wy))
}

/// As [`interp2`], x searched from its hint, y from its memo (the same bits).
pub fn interp2_near(xs: &[f64], ys: &[f64], rows: &[Axis], x: f64, y: f64, hint: (&Hint, &Memo)) -> f64 {
    let (j, wy) = locate_memo(ys, y, hint.1);
    let (i, w) = if xs.len() == 1 { (0, 0.0) } else { locate_near(xs, x, hint.0) };
    bilinear(xs.len() == 1, ys.len() == 1, rows, (i, w), (j, wy))
}

/// A 2-D table's value at a point and its partial derivatives there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sloped {
    /// z(x, y): the bits of [`interp2`].
    pub value: f64,
    /// ∂z/∂x: the cell's slope along x at y, zero where x is clamped.
    pub d_dx: f64,
    /// ∂z/∂y: the cell's slope along y at x, zero where y is clamped.
    pub d_dy: f64,
}

/// As [`interp2_near`] (the value's bits), with the table's partial
/// derivatives at the point: the bilinear cell's own, exact inside the
/// cell (on a breakpoint, the segment below it).
pub fn interp2_near_sloped(xs: &[f64], ys: &[f64], rows: &[Axis], x: f64, y: f64, hint: (&Hint, &Memo)) -> Sloped {
    let (j, wy) = locate_memo(ys, y, hint.1);
    let single_x = xs.len() == 1;
    let (i, w) = if single_x { (0, 0.0) } else { locate_near(xs, x, hint.0) };
    let along = |r: &[f64]| if single_x { r[0] } else { r[i] + w * (r[i + 1] - r[i]) };
    // a row's rise over the cell along x (zero where x is clamped)
    let x_inside = inside(xs, x);
    let rise = |r: &[f64]| if x_inside { r[i + 1] - r[i] } else { 0.0 };
    let a = along(&rows[j]);
    let dx = if x_inside { xs[i + 1] - xs[i] } else { 1.0 };
    if ys.len() == 1 {
        return Sloped { value: a, d_dx: rise(&rows[j]) / dx, d_dy: 0.0 };
    }
    let b = along(&rows[j + 1]);
    let (ra, rb) = (rise(&rows[j]), rise(&rows[j + 1]));
    let d_dy = if inside(ys, y) { (b - a) / (ys[j + 1] - ys[j]) } else { 0.0 };
    Sloped { value: a + wy * (b - a), d_dx: (ra + wy * (rb - ra)) / dx, d_dy }
}

/// The value between four located entries (x along a row, then y).
#[inline]
fn bilinear(single_x: bool, single_y: bool, rows: &[Axis], (i, w): (usize, f64), (j, wy): (usize, f64)) -> f64 {
    let along = |r: &[f64]| if single_x { r[0] } else { r[i] + w * (r[i + 1] - r[i]) };
    let a = along(&rows[j]);
    if single_y {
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

    /// A hint changes where the search starts, never what it finds: every
    /// x (between, on and beyond the breakpoints) from every hint gives
    /// the bits of the scan from the start, and the next search from the
    /// hint it left does too.
    #[test]
    fn a_hint_finds_what_the_scan_finds() {
        let axis = [-3.0, -1.0, 0.0, 0.5, 2.0, 7.0, 7.25, 100.0];
        let mut xs: std::vec::Vec<f64> = axis.to_vec();
        for w in axis.windows(2) {
            xs.extend([w[0] + 0.25 * (w[1] - w[0]), 0.5 * (w[0] + w[1]), w[1] - 1e-12]);
        }
        xs.extend([-1e9, 1e9, f64::MIN_POSITIVE, -0.0]);
        for &x in &xs {
            for start in 0..40u8 {
                let hint = Hint(Cell::new(start));
                let (i, w) = locate(&axis, x);
                let (hi, hw) = locate_near(&axis, x, &hint);
                assert_eq!((i, w.to_bits()), (hi, hw.to_bits()), "x = {x}, hint {start}");
                for &y in &xs {
                    let (j, wy) = locate(&axis, y);
                    let (hj, hwy) = locate_near(&axis, y, &hint);
                    assert_eq!((j, wy.to_bits()), (hj, hwy.to_bits()), "x = {y} after {x}, hint {start}");
                }
            }
        }
        let mut rows = Rows::new();
        for j in 0..3 {
            rows.push(Axis::from_iter(axis.iter().map(|a| a * a + f64::from(j)))).unwrap();
        }
        let ys = [0.0, 1.0, 4.0];
        let hints = (Hint::default(), Memo::default());
        for &x in &xs {
            for y in [-1.0, 0.0, 0.3, 1.0, 2.5, 9.0] {
                let plain = interp2(&axis, &ys, &rows, x, y);
                let near = interp2_near(&axis, &ys, &rows, x, y, (&hints.0, &hints.1));
                assert_eq!(plain.to_bits(), near.to_bits(), "({x}, {y})");
            }
        }
    }

    /// A memo returns what a search from its hint finds, and for any x but
    /// NaN what the scan from the start finds, over any run of look-ups:
    /// repeats of one x (the memo's case), alternations, ±0, the ends, NaN
    /// (whose segment is wherever the search starts), a memo cloned midway.
    #[test]
    fn a_memo_finds_what_the_search_finds() {
        let axis = [-3.0, -1.0, 0.0, 0.5, 2.0, 7.0, 7.25, 100.0];
        let mut xs: std::vec::Vec<f64> = axis.to_vec();
        for w in axis.windows(2) {
            xs.extend([w[0] + 0.25 * (w[1] - w[0]), w[1] - 1e-12]);
        }
        xs.extend([-1e9, 1e9, f64::INFINITY, f64::NAN, -f64::NAN, -0.0, 1e-300, -1e-300]);
        let bits = |(i, w): (usize, f64)| (i, w.to_bits());
        let (memo, hint) = (Memo::default(), Hint::default());
        let (mut hits, mut n) = (0, 0);
        for &x in &xs {
            for &y in &xs {
                // every pair as the run x, x, y, y, x, y
                for z in [x, x, y, y, x, y] {
                    let kept = memo.x_bits.get() == z.to_bits();
                    let found = bits(locate_memo(&axis, z, &memo));
                    assert_eq!(found, bits(locate_near(&axis, z, &hint)), "{z} after ({x}, {y})");
                    if !z.is_nan() {
                        assert_eq!(found, bits(locate(&axis, z)), "{z} after ({x}, {y})");
                    }
                    hits += usize::from(kept && z > axis[0] && z < axis[7]);
                    n += 1;
                }
                let (clone, clone_hint) = (memo.clone(), hint.clone());
                assert_eq!(bits(locate_memo(&axis, y, &clone)), bits(locate_near(&axis, y, &clone_hint)));
            }
        }
        // the memo was read, not only written
        assert_eq!(n, 6 * xs.len() * xs.len());
        assert!(hits > n / 4, "{hits} of {n}");
    }

    /// The sloped look-up gives the plain one's value bits, and the cell's
    /// own derivatives: a one-sided difference of the plain look-up agrees
    /// with them (on a breakpoint, the difference from below does: the
    /// segment below is the one taken), along both axes; zero where the
    /// point is clamped, flat in that axis; one breakpoint in y is a row.
    #[test]
    fn a_sloped_look_up_is_the_cells_own_derivative() {
        let xs = [0.0, 600.0, 800.0, 1000.0, 1500.0, 7500.0];
        let ys = [0.0, 2.0, 5.0, 10.0, 100.0];
        let mut rows = Rows::new();
        for (j, y) in ys.iter().enumerate() {
            // curved across cells and rows, and a different shape in each
            rows.push(Axis::from_iter(
                xs.iter().map(|x| (x * 0.01 + y) * (1.0 + j as f64) - 0.002 * x * y + (x * x) * 1e-5),
            ))
            .unwrap();
        }
        let plain = |x: f64, y: f64| interp2(&xs, &ys, &rows, x, y);
        let hints = (Hint::default(), Memo::default());
        let (h, mut checked) = (1e-7, 0);
        let mut points: std::vec::Vec<f64> = xs.to_vec();
        points.extend((0..=160).map(|k| -200.0 + 8000.0 * f64::from(k) / 160.0));
        for &x in &points {
            for y in [-1.0, 0.0, 0.7, 2.0, 3.3, 5.0, 7.0, 55.5, 100.0, 120.0] {
                let s = interp2_near_sloped(&xs, &ys, &rows, x, y, (&hints.0, &hints.1));
                assert_eq!(s.value.to_bits(), plain(x, y).to_bits(), "value at ({x}, {y})");
                let near = |a: f64, b: f64, scale: f64| (a - b).abs() <= 1e-5 * (1.0 + scale.abs());
                // the slopes from below (on a breakpoint, the segment taken)
                let below_x = (plain(x, y) - plain(x - h * (1.0 + x.abs()), y)) / (h * (1.0 + x.abs()));
                let below_y = (plain(x, y) - plain(x, y - h * (1.0 + y.abs()))) / (h * (1.0 + y.abs()));
                if x > xs[0] && x < xs[5] {
                    assert!(near(s.d_dx, below_x, s.d_dx), "d/dx at ({x}, {y}): {} against {below_x}", s.d_dx);
                } else {
                    assert_eq!(s.d_dx, 0.0, "clamped in x at ({x}, {y})");
                }
                if y > ys[0] && y < ys[4] {
                    assert!(near(s.d_dy, below_y, s.d_dy), "d/dy at ({x}, {y}): {} against {below_y}", s.d_dy);
                    checked += 1;
                } else {
                    assert_eq!(s.d_dy, 0.0, "clamped in y at ({x}, {y})");
                }
            }
        }
        assert!(checked > 900, "{checked}");
        // one row: the row's slope, nothing along y
        let one = [ys[1]];
        let row = &rows[1..2];
        let s = interp2_near_sloped(&xs, &one, row, 700.0, 3.0, (&hints.0, &hints.1));
        assert_eq!(s.value.to_bits(), interp2(&xs, &one, row, 700.0, 3.0).to_bits());
        assert_eq!((s.d_dx, s.d_dy), ((row[0][2] - row[0][1]) / 200.0, 0.0));
        // a 1-D located slope: the segment's, zero when clamped or single
        let at = |x: f64| Located::on(&xs, x).slope(&xs, &rows[0]);
        assert_eq!(at(700.0), (rows[0][2] - rows[0][1]) / 200.0);
        assert_eq!(at(800.0), (rows[0][2] - rows[0][1]) / 200.0, "on a breakpoint: the segment below");
        assert_eq!((at(-1.0), at(0.0), at(7500.0), at(9e3), at(f64::NAN)), (0.0, 0.0, 0.0, 0.0, 0.0));
        assert_eq!(Located::on(&[3.0], 2.0).slope(&[3.0], &[5.0]), 0.0);
        assert_eq!(Located::near(&xs, 900.0, &Hint::default()).slope(&xs, &rows[2]), (rows[2][3] - rows[2][2]) / 200.0);
    }

    /// A two-knot axis (the shortest a table has) through each search:
    /// the scan, the hint's and the memo's all find its one cell inside it
    /// (#32: `n < 2` read as `n <= 2` in `locate_near` and `locate_memo`
    /// clamped every such look-up to the first knot).
    #[test]
    fn a_two_knot_axis_is_searched_as_any_other() {
        let xs = [0.0, 10.0];
        let ys = [0.0, 100.0];
        let rows: [Axis; 2] = [Vec::from_slice(&[0.0, 100.0]).unwrap(), Vec::from_slice(&[0.0, 200.0]).unwrap()];
        let (hint, memo) = (Hint::default(), Memo::default());
        for x in [2.5, 5.0, 7.5, 5.0] {
            assert_eq!(Located::on(&xs, x).value(&ys), 10.0 * x);
            assert_eq!(Located::near(&xs, x, &hint).value(&ys), 10.0 * x, "the hint's search at {x}");
            let want = interp2(&xs, &xs, &rows, x, 5.0);
            assert!(want > 0.0);
            assert_eq!(interp2_near(&xs, &xs, &rows, x, 5.0, (&hint, &memo)), want, "the memo's at {x}");
        }
    }

    #[test]
    fn refuses_bad_axes() {
        assert_eq!(check_axis(&[0.0, 1.0, 1.0]), Err(TableError::NotIncreasing { index: 2 }));
        assert_eq!(check_axis(&[0.0, f64::NAN]), Err(TableError::NotFinite { index: 1 }));
        assert_eq!(check_1d(&[0.0, 1.0], &[1.0]), Err(TableError::Shape { expected: 2, found: 1 }));
    }
}
