//! Drive cycles: a speed trace the DRIVER node follows (EPA UDDS and HWFET
//! built in, any `time_s,speed_mps` CSV), and the EPA's tolerance on how
//! well it was followed.
use std::path::Path;

/// A speed trace: target speed at increasing times, linear between them.
#[derive(Clone, Debug, PartialEq)]
pub struct Cycle {
    /// Name (the built-in's, or the file's stem).
    pub name: String,
    /// Times, strictly increasing, from 0.
    pub time_s: Vec<f64>,
    /// Target speeds, ≥ 0.
    pub speed_mps: Vec<f64>,
}

/// The EPA's schedules, built in (`sim/cycles/README.md` has their provenance).
pub const BUILT_IN: [(&str, &str); 2] =
    [("udds", include_str!("../cycles/udds.csv")), ("hwfet", include_str!("../cycles/hwfet.csv"))];

/// The longest trace taken (a scenario's longest run).
pub const MAX_DURATION_S: f64 = 36_000.0;

/// The EPA's speed tolerance: ±2 mph (40 CFR 86.115-78).
pub const EPA_SPEED_TOLERANCE_MPS: f64 = 2.0 * 0.44704;
/// The EPA's time tolerance: ±1 s.
pub const EPA_TIME_TOLERANCE_S: f64 = 1.0;

/// Why a cycle did not load: the file, the line (1-based, the header is
/// line 1) and what was wrong there.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("{origin}:{line}: {what}")]
pub struct CycleError {
    /// The file (or built-in name).
    pub origin: String,
    /// The line (0: the file as a whole).
    pub line: usize,
    /// What was wrong.
    pub what: String,
}

impl Cycle {
    /// Parses a `time_s,speed_mps` CSV (header first; the columns may come
    /// in either order, other columns are ignored). `origin` names it in
    /// errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, CycleError> {
        let err = |line: usize, what: String| CycleError { origin: origin.to_string(), line, what };
        let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
        let Some((h, header)) = lines.next() else {
            return Err(err(0, "empty file: expected a header `time_s,speed_mps` and rows".into()));
        };
        let cols: Vec<&str> = header.split(',').map(str::trim).collect();
        let col = |name: &str| {
            cols.iter()
                .position(|c| *c == name)
                .ok_or_else(|| err(h + 1, format!("missing column `{name}` (the header has: {})", cols.join(", "))))
        };
        let (ct, cv) = (col("time_s")?, col("speed_mps")?);
        let (mut time_s, mut speed_mps) = (Vec::new(), Vec::new());
        for (i, l) in lines {
            let n = i + 1;
            let fields: Vec<&str> = l.split(',').map(str::trim).collect();
            let field = |c: usize, name: &str| -> Result<f64, CycleError> {
                let s = fields.get(c).ok_or_else(|| err(n, format!("no `{name}` value")))?;
                let v: f64 = s.parse().map_err(|_| err(n, format!("`{name}` is not a number: {s:?}")))?;
                if v.is_finite() { Ok(v) } else { Err(err(n, format!("`{name}` is not finite: {s}"))) }
            };
            let (t, v) = (field(ct, "time_s")?, field(cv, "speed_mps")?);
            if v < 0.0 {
                return Err(err(n, format!("negative speed {v} m/s")));
            }
            if t > MAX_DURATION_S {
                return Err(err(n, format!("time {t} s is beyond {MAX_DURATION_S} s (10 h, a scenario's longest)")));
            }
            if v > 100.0 {
                return Err(err(n, format!("speed {v} m/s is beyond 100 m/s: is it in km/h or mph?")));
            }
            if let Some(&last) = time_s.last() {
                if t <= last {
                    return Err(err(n, format!("time {t} s does not increase (the line before has {last} s)")));
                }
            } else if t != 0.0 {
                return Err(err(n, format!("the first time must be 0 s, not {t}")));
            }
            time_s.push(t);
            speed_mps.push(v);
        }
        if time_s.len() < 2 {
            return Err(err(0, "needs at least two rows".into()));
        }
        let name = Path::new(origin).file_stem().and_then(|s| s.to_str()).unwrap_or(origin).to_string();
        Ok(Cycle { name, time_s, speed_mps })
    }

    /// A built-in cycle by name (`udds`, `hwfet`).
    pub fn built_in(name: &str) -> Option<Self> {
        BUILT_IN.iter().find(|(n, _)| *n == name).map(|(n, text)| {
            let mut c = Cycle::parse(text, n).expect("the built-in cycles parse (tested)");
            c.name = n.to_string();
            c
        })
    }

    /// A built-in by name, or a CSV file.
    pub fn load(name_or_path: &str) -> Result<Self, CycleError> {
        if let Some(c) = Cycle::built_in(name_or_path) {
            return Ok(c);
        }
        let text = std::fs::read_to_string(name_or_path).map_err(|e| CycleError {
            origin: name_or_path.to_string(),
            line: 0,
            what: format!("not a built-in cycle (udds, hwfet) and not a readable file: {e}"),
        })?;
        Cycle::parse(&text, name_or_path)
    }

    /// The last time.
    pub fn duration_s(&self) -> f64 {
        *self.time_s.last().unwrap_or(&0.0)
    }

    /// Target speed at `t_s`, linear between rows, 0 outside the trace.
    pub fn speed_at(&self, t_s: f64) -> f64 {
        if !self.covers(t_s) {
            return 0.0;
        }
        self.between_rows(self.time_s.partition_point(|x| *x <= t_s), t_s)
    }

    /// As [`Cycle::speed_at`], the same bits, with the row search started
    /// from `cursor`: the count of rows at or before the time last asked
    /// (`partition_point`'s answer), which this moves on. A driver asks for
    /// times a tick apart, so the walk is a row or none where the binary
    /// search took eleven steps on UDDS's 1370 rows.
    pub fn speed_at_from(&self, t_s: f64, cursor: &mut usize) -> f64 {
        if !self.covers(t_s) {
            return 0.0;
        }
        let t = &self.time_s;
        let mut k = (*cursor).min(t.len());
        while k < t.len() && t[k] <= t_s {
            k += 1;
        }
        while k > 0 && t[k - 1] > t_s {
            k -= 1;
        }
        *cursor = k;
        self.between_rows(k, t_s)
    }

    /// Whether `t_s` is on the trace (a trace has two rows or more).
    fn covers(&self, t_s: f64) -> bool {
        self.time_s.len().min(self.speed_mps.len()) >= 2 && !(t_s < 0.0 || t_s > self.duration_s())
    }

    /// The linear interpolation at `t_s` on the segment ending at row
    /// `rows_at_or_before` (clamped to the trace's segments).
    fn between_rows(&self, rows_at_or_before: usize, t_s: f64) -> f64 {
        let (t, v) = (&self.time_s, &self.speed_mps);
        let i = rows_at_or_before.clamp(1, t.len().min(v.len()) - 1);
        let (t0, t1) = (t[i - 1], t[i]);
        let (v0, v1) = (v[i - 1], v[i]);
        v0 + (v1 - v0) * (t_s - t0) / (t1 - t0)
    }

    /// Distance of the trace itself (trapezoids).
    pub fn distance_m(&self) -> f64 {
        self.time_s.windows(2).zip(self.speed_mps.windows(2)).map(|(t, v)| (t[1] - t[0]) * (v[0] + v[1]) / 2.0).sum()
    }

    /// The EPA's envelope at `t_s`: the lowest and highest target within
    /// ±1 s (from the rows and the interpolated ends), widened by ±2 mph.
    pub fn envelope_mps(&self, t_s: f64) -> (f64, f64) {
        let (a, b) = (t_s - EPA_TIME_TOLERANCE_S, t_s + EPA_TIME_TOLERANCE_S);
        let (mut lo, mut hi) = (self.speed_at(a).min(self.speed_at(b)), self.speed_at(a).max(self.speed_at(b)));
        let from = self.time_s.partition_point(|x| *x < a);
        for (t, v) in self.time_s[from..].iter().zip(&self.speed_mps[from..]) {
            if *t > b {
                break;
            }
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
        (lo - EPA_SPEED_TOLERANCE_MPS, hi + EPA_SPEED_TOLERANCE_MPS)
    }

    /// How closely `speeds` (at `times`) followed the trace.
    pub fn tracking(&self, times_s: &[f64], speeds_mps: &[f64]) -> Tracking {
        let mut r = Tracking::default();
        let mut inside_before = true;
        for (k, (&t, &v)) in times_s.iter().zip(speeds_mps).enumerate() {
            let dt = times_s.get(k + 1).map_or(0.0, |n| n - t);
            let (lo, hi) = self.envelope_mps(t);
            let err = v - self.speed_at(t);
            r.max_abs_error_mps = r.max_abs_error_mps.max(err.abs());
            r.rms_error_mps += err * err * dt;
            let inside = (lo..=hi).contains(&v);
            if !inside {
                r.violation_s += dt;
                if inside_before {
                    r.violations += 1;
                }
                r.worst_excess_mps = r.worst_excess_mps.max((lo - v).max(v - hi));
            }
            inside_before = inside;
        }
        let span = times_s.last().unwrap_or(&0.0) - times_s.first().unwrap_or(&0.0);
        r.rms_error_mps = if span > 0.0 { (r.rms_error_mps / span).sqrt() } else { 0.0 };
        r
    }
}

/// Tracking against the EPA's tolerance (±2 mph within ±1 s).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tracking {
    /// Times the speed left the envelope.
    pub violations: u32,
    /// Total time outside it.
    pub violation_s: f64,
    /// Farthest outside it.
    pub worst_excess_mps: f64,
    /// Largest |speed − target| at the same instant.
    pub max_abs_error_mps: f64,
    /// RMS of speed − target at the same instant.
    pub rms_error_mps: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn built_ins_are_the_epa_schedules() {
        let u = Cycle::built_in("udds").unwrap();
        assert_eq!((u.duration_s(), u.time_s.len()), (1369.0, 1370));
        assert!((u.distance_m() - 11_990.0).abs() < 10.0, "{}", u.distance_m());
        let h = Cycle::built_in("hwfet").unwrap();
        assert_eq!(h.duration_s(), 765.0);
        assert!((h.distance_m() - 16_510.0).abs() < 10.0, "{}", h.distance_m());
    }

    #[test]
    fn interpolates_between_rows() {
        let c = Cycle::parse("time_s,speed_mps\n0,0\n2,4\n3,4\n", "c.csv").unwrap();
        assert_eq!((c.speed_at(1.0), c.speed_at(2.5), c.speed_at(9.0)), (2.0, 4.0, 0.0));
        assert_eq!(c.name, "c");
        // the envelope at 1 s spans the targets at 0 .. 2 s
        let (lo, hi) = c.envelope_mps(1.0);
        assert_eq!((lo, hi), (-EPA_SPEED_TOLERANCE_MPS, 4.0 + EPA_SPEED_TOLERANCE_MPS));
    }

    /// The cursor's walk finds what the binary search finds, bit for bit:
    /// forward a tick at a time (the driver), jumps both ways, the rows
    /// themselves, before and past the trace, a cursor past the end.
    #[test]
    fn speed_at_from_is_speed_at() {
        let u = Cycle::built_in("udds").unwrap();
        let mut times: Vec<f64> = (0..140_000).map(|k| k as f64 * 0.01 + 0.6).collect();
        times.extend([1369.0, 0.0, 700.0, 3.0, 1368.99, -1.0, 1400.0, 5.5, 1e9, 1e-300, 699.999]);
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        times.extend((0..10_000).map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 1_400_000) as f64 / 1000.0 - 10.0
        }));
        for start in [0, 700, 1370, usize::MAX] {
            let mut cursor = start;
            for &t in &times {
                assert_eq!(u.speed_at_from(t, &mut cursor).to_bits(), u.speed_at(t).to_bits(), "t {t}, from {start}");
                let rows = u.time_s.partition_point(|r| *r <= t);
                assert!(!(0.0..=1369.0).contains(&t) || cursor == rows, "t {t}: cursor {cursor}, rows {rows}");
            }
        }
        // no trace to follow: zero, not a panic
        let empty = Cycle { name: "empty".into(), time_s: vec![], speed_mps: vec![] };
        assert_eq!((empty.speed_at(0.0), empty.speed_at_from(0.0, &mut 5)), (0.0, 0.0));
    }

    #[test]
    fn bad_files_name_the_file_and_line() {
        let cases = [
            ("", "c.csv:0: empty file"),
            ("time_s,v\n0,1\n", "c.csv:1: missing column `speed_mps`"),
            ("time_s,speed_mps\n0,0\n1,2\n1,3\n", "c.csv:4: time 1 s does not increase"),
            ("time_s,speed_mps\n0,0\n1,-2\n", "c.csv:3: negative speed"),
            ("time_s,speed_mps\n0,0\n1,NaN\n", "c.csv:3: `speed_mps` is not finite"),
            ("time_s,speed_mps\n0,0\n1,abc\n", "c.csv:3: `speed_mps` is not a number"),
            ("time_s,speed_mps\n0,0\n1\n", "c.csv:3: no `speed_mps` value"),
            ("time_s,speed_mps\n0,0\n", "c.csv:0: needs at least two rows"),
            ("time_s,speed_mps\n5,0\n6,1\n", "c.csv:2: the first time must be 0 s"),
            ("time_s,speed_mps\n0,0\n1e9,1\n", "c.csv:3: time 1000000000 s is beyond 36000 s"),
            ("time_s,speed_mps\n0,0\n1,250\n", "c.csv:3: speed 250 m/s is beyond 100 m/s"),
        ];
        for (text, want) in cases {
            let e = Cycle::parse(text, "c.csv").unwrap_err().to_string();
            assert!(e.starts_with(want), "{text:?}: {e}");
        }
        let e = Cycle::load("no/such.csv").unwrap_err().to_string();
        assert!(e.starts_with("no/such.csv:0: not a built-in cycle"), "{e}");
    }

    #[test]
    fn tracking_counts_leaving_the_envelope() {
        let c = Cycle::parse("time_s,speed_mps\n0,0\n10,10\n20,10\n", "c.csv").unwrap();
        let times: Vec<f64> = (0..2000).map(|k| k as f64 * 0.01).collect();
        let exact: Vec<f64> = times.iter().map(|t| c.speed_at(*t)).collect();
        assert_eq!(c.tracking(&times, &exact).violations, 0);
        // 1.5 s late on the ramp (1 m/s² · 1.5 s): 0.5 s beyond ±1 s is 0.5 m/s,
        // inside ±0.894 m/s; 3 s late is 2 m/s behind, 1.1 m/s outside
        let late = |lag: f64| times.iter().map(|t| c.speed_at(t - lag)).collect::<Vec<_>>();
        assert_eq!(c.tracking(&times, &late(1.5)).violations, 0);
        let r = c.tracking(&times, &late(3.0));
        assert_eq!(r.violations, 1);
        assert!(r.violation_s > 5.0 && r.worst_excess_mps > 1.0, "{r:?}");
        // two excursions count twice
        let mut two = exact.clone();
        for k in [300, 301, 1500, 1501] {
            two[k] += 3.0;
        }
        let r = c.tracking(&times, &two);
        assert_eq!(r.violations, 2);
        assert!((r.violation_s - 0.04).abs() < 1e-9, "{r:?}");
    }
}
