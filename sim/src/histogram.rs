//! A fixed-size histogram of durations in µs, for processes that run for
//! hours: step lateness, round trips. Memory does not grow with the count
//! (a `Vec` of every value grew by 100 entries a second, issue #32).
//!
//! Values under [`EXACT_BELOW_US`] have a bucket each, so their percentiles
//! are the ones a sorted list gives. Above, each power of two is cut into
//! [`SUB_BUCKETS`] buckets (as HdrHistogram does with 2 significant
//! digits): a percentile there is the lowest value of its bucket, at most
//! 1/64 (1.6 %) below the true one. The maximum is kept exactly.

/// Values below this many µs (2.048 ms) are counted exactly.
pub const EXACT_BELOW_US: u64 = 1 << EXACT_BITS;
const EXACT_BITS: u32 = 11;
/// Buckets per power of two above [`EXACT_BELOW_US`].
pub const SUB_BUCKETS: u64 = 1 << SUB_BITS;
const SUB_BITS: u32 = 6;
/// Powers of two above the exact range: up to 2^64 µs.
const OCTAVES: usize = (64 - EXACT_BITS) as usize;
const BUCKETS: usize = EXACT_BELOW_US as usize + OCTAVES * SUB_BUCKETS as usize;

/// Counts of durations in µs, in 5,440 buckets (43 KiB), whatever the count.
#[derive(Clone)]
pub struct MicrosHistogram {
    counts: Box<[u64; BUCKETS]>,
    count: u64,
    max_us: u64,
}

impl Default for MicrosHistogram {
    fn default() -> Self {
        MicrosHistogram { counts: Box::new([0; BUCKETS]), count: 0, max_us: 0 }
    }
}

impl std::fmt::Debug for MicrosHistogram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "MicrosHistogram {{ count: {}, (p50, p99, max) µs: {:?} }}", self.count, self.percentiles())
    }
}

/// The bucket of `us`.
fn bucket(us: u64) -> usize {
    if us < EXACT_BELOW_US {
        return us as usize;
    }
    // the power of two: 2^octave_bits <= us < 2^(octave_bits + 1)
    let octave_bits = 63 - us.leading_zeros();
    let sub = (us >> (octave_bits - SUB_BITS)) & (SUB_BUCKETS - 1);
    EXACT_BELOW_US as usize + (octave_bits - EXACT_BITS) as usize * SUB_BUCKETS as usize + sub as usize
}

/// The lowest value that falls in bucket `i`.
fn lowest_of(i: usize) -> u64 {
    let i = i as u64;
    if i < EXACT_BELOW_US {
        return i;
    }
    let octave = (i - EXACT_BELOW_US) / SUB_BUCKETS;
    let sub = (i - EXACT_BELOW_US) % SUB_BUCKETS;
    let octave_bits = octave as u32 + EXACT_BITS;
    (1u64 << octave_bits) | (sub << (octave_bits - SUB_BITS))
}

impl MicrosHistogram {
    /// Counts one value.
    pub fn record(&mut self, us: u64) {
        if let Some(c) = self.counts.get_mut(bucket(us)) {
            *c += 1;
        }
        self.count += 1;
        self.max_us = self.max_us.max(us);
    }

    /// Values counted.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The value of rank `round((n − 1) q)` in sorted order (the rule of
    /// [`crate::percentiles`]), as the lowest value of its bucket; 0 for none.
    pub fn quantile(&self, q: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((self.count as f64 - 1.0) * q.clamp(0.0, 1.0)).round() as u64;
        let mut seen = 0u64;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen > rank {
                // the top bucket's values are at most the maximum
                return lowest_of(i).min(self.max_us);
            }
        }
        self.max_us
    }

    /// p50, p99 and max, µs (0 for none), as [`crate::percentiles`] gives them.
    pub fn percentiles(&self) -> (u64, u64, u64) {
        (self.quantile(0.5), self.quantile(0.99), self.max_us)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_are_ordered_and_each_lowest_value_is_its_own() {
        let mut last = 0;
        for i in 1..BUCKETS {
            let v = lowest_of(i);
            assert!(v > last, "bucket {i}: {v} after {last}");
            assert_eq!(bucket(v), i, "{v}");
            assert_eq!(bucket(v - 1), i - 1, "{v} - 1");
            last = v;
        }
        assert_eq!(bucket(u64::MAX), BUCKETS - 1);
    }

    #[test]
    fn percentiles_below_two_ms_are_those_of_the_sorted_values() {
        let v: Vec<u64> = (0..10_007u64).map(|i| (i * 7919) % 2048).collect();
        let mut h = MicrosHistogram::default();
        for &x in &v {
            h.record(x);
        }
        assert_eq!(h.percentiles(), crate::percentiles(v));
        assert_eq!(h.count(), 10_007);
        assert_eq!(MicrosHistogram::default().percentiles(), (0, 0, 0));
    }

    #[test]
    fn above_two_ms_a_percentile_is_within_a_sixty_fourth_below() {
        let v: Vec<u64> = (0..50_000u64).map(|i| 2_048 + (i * 104_729) % 5_000_000).collect();
        let mut h = MicrosHistogram::default();
        for &x in &v {
            h.record(x);
        }
        let exact = crate::percentiles(v);
        let got = h.percentiles();
        for (g, e) in [(got.0, exact.0), (got.1, exact.1)] {
            assert!(g <= e && (e - g) as f64 <= e as f64 / 64.0, "{g} against {e}");
        }
        assert_eq!(got.2, exact.2);
    }

    #[test]
    fn its_size_does_not_grow_with_the_count() {
        let mut h = MicrosHistogram::default();
        for i in 0..1_000_000u64 {
            h.record(i % 50_000);
        }
        assert_eq!(std::mem::size_of_val(&*h.counts), BUCKETS * 8);
        assert_eq!(h.count(), 1_000_000);
        assert_eq!(h.percentiles().2, 49_999);
    }
}
