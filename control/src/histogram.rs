//! The wire form of the timing histograms that the farm's processes send in their control
//! messages (actors: round trip, answer, env step; the server: batch compute), and that the farm
//! merges: nanoseconds, `[[value, count], ...]` over the recorded values.

use hdrhistogram::Histogram;

/// An empty histogram of nanoseconds, 1 ns to 10 minutes, 3 significant digits.
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 600_000_000_000, 3).expect("valid bounds")
}

/// Records `ns` (at least 1; a value past the range, over 10 minutes, is dropped).
pub fn record(h: &mut Histogram<u64>, ns: u64) {
    let _ = h.record(ns.max(1));
}

/// `[(value, count), ...]` of every recorded value.
pub fn to_pairs(h: &Histogram<u64>) -> Vec<(u64, u64)> {
    h.iter_recorded()
        .map(|v| (v.value_iterated_to(), v.count_at_value()))
        .collect()
}

/// Adds the counts of `pairs` (as [`to_pairs`] writes them) to `into`.
pub fn add_pairs(into: &mut Histogram<u64>, pairs: &[(u64, u64)]) {
    for &(v, c) in pairs {
        let _ = into.record_n(v.max(1), c);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_round_trip_and_merge() {
        let mut a = histogram();
        for ns in [0, 5, 5, 1_000, 2_000_000] {
            record(&mut a, ns);
        }
        let mut merged = histogram();
        add_pairs(&mut merged, &to_pairs(&a));
        add_pairs(&mut merged, &to_pairs(&a));
        assert_eq!(merged.len(), 10);
        assert_eq!(merged.count_at(5), 4);
        assert_eq!(merged.min(), 1, "zero is recorded as 1 ns");
        assert!(merged.equivalent(merged.max(), 2_000_000));
    }
}
