//! The statistics of the report: what the paper's tables show (mean ± std over seeds), and the
//! robust aggregates rliable recommends (Agarwal et al. 2021, which the paper cites for its
//! performance profiles): the interquartile mean with a 95% stratified bootstrap confidence
//! interval, seeded so that a report can be reproduced, and performance profiles.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Mean and population standard deviation (None for no values).
pub fn mean_std(xs: &[f64]) -> Option<(f64, f64)> {
    if xs.is_empty() {
        return None;
    }
    let m = xs.iter().sum::<f64>() / xs.len() as f64;
    Some((
        m,
        (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / xs.len() as f64).sqrt(),
    ))
}

/// The interquartile mean: the mean of the middle 50% of the values, with the values at the
/// 25% and 75% boundaries weighted by the fraction of them inside (rliable's
/// `scipy.stats.trim_mean(x, 0.25)` for sizes divisible by 4, and its continuous form otherwise).
pub fn iqm(xs: &[f64]) -> Option<f64> {
    if xs.is_empty() {
        return None;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len() as f64;
    let (lo, hi) = (0.25 * n, 0.75 * n);
    let mut sum = 0.0;
    for (i, x) in v.iter().enumerate() {
        // The share of [i, i+1) inside [lo, hi).
        let w = ((i as f64 + 1.0).min(hi) - (i as f64).max(lo)).max(0.0);
        sum += w * x;
    }
    Some(sum / (hi - lo))
}

/// A point estimate with its confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    /// The statistic on the data itself.
    pub point: f64,
    /// Lower bound.
    pub lo: f64,
    /// Upper bound.
    pub hi: f64,
}

/// The 95% percentile-bootstrap interval of `stat` over `strata`: each resample draws, within
/// every stratum (a task, in rliable), as many runs as it has, with replacement; `stat` is then
/// taken over the pooled resample. `reps` resamples from a ChaCha8 stream seeded with `seed`.
pub fn stratified_bootstrap(
    strata: &[Vec<f64>],
    stat: impl Fn(&[f64]) -> Option<f64>,
    reps: usize,
    seed: u64,
) -> Option<Interval> {
    let pooled: Vec<f64> = strata.iter().flatten().copied().collect();
    let point = stat(&pooled)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut values = Vec::with_capacity(reps);
    let mut sample = Vec::with_capacity(pooled.len());
    for _ in 0..reps {
        sample.clear();
        for s in strata.iter().filter(|s| !s.is_empty()) {
            for _ in 0..s.len() {
                sample.push(s[rng.gen_range(0..s.len())]);
            }
        }
        values.extend(stat(&sample));
    }
    values.sort_by(f64::total_cmp);
    let q =
        |p: f64| values[((p * (values.len() - 1) as f64).round() as usize).min(values.len() - 1)];
    Some(Interval {
        point,
        lo: q(0.025),
        hi: q(0.975),
    })
}

/// A performance profile: for each threshold tau, the fraction of `scores` strictly above it
/// (the paper's Figure 4, left).
pub fn performance_profile(scores: &[f64], taus: &[f64]) -> Vec<f64> {
    taus.iter()
        .map(|&t| {
            if scores.is_empty() {
                0.0
            } else {
                scores.iter().filter(|&&s| s > t).count() as f64 / scores.len() as f64
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_values_give_known_statistics() {
        let (m, s) = mean_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap();
        assert_eq!((m, s), (5.0, 2.0));
        // Eight values: the IQM is the mean of the middle four (2, 3, 4, 5).
        assert_eq!(
            iqm(&[1.0, 100.0, 3.0, 4.0, 5.0, 6.0, 2.0, -50.0]),
            Some(3.5)
        );
        // Five values: 1.25 of them trimmed at each end.
        let five = iqm(&[1.0, 2.0, 3.0, 4.0, 5.0]).unwrap();
        assert!((five - 3.0).abs() < 1e-12, "{five}");
        let six = iqm(&[0.0, 0.0, 1.0, 2.0, 10.0, 10.0]).unwrap();
        assert!(
            (six - (0.5 * 0.0 + 1.0 + 2.0 + 0.5 * 10.0) / 3.0).abs() < 1e-12,
            "{six}"
        );
        assert_eq!(mean_std(&[]), None);
        assert_eq!(iqm(&[]), None);
    }

    #[test]
    fn bootstrap_intervals_contain_the_estimate_and_repeat_with_their_seed() {
        let strata: Vec<Vec<f64>> = vec![
            (0..15).map(|i| (i * i) as f64 * 0.37).collect(),
            (0..9).map(|i| 50.0 + (i as f64).sqrt() * 3.1).collect(),
        ];
        let a = stratified_bootstrap(&strata, iqm, 2000, 7).unwrap();
        assert!(a.lo <= a.point && a.point <= a.hi, "{a:?}");
        assert!(a.lo < a.hi);
        assert_eq!(
            a,
            stratified_bootstrap(&strata, iqm, 2000, 7).unwrap(),
            "same seed, same interval"
        );
        assert_ne!(a, stratified_bootstrap(&strata, iqm, 2000, 8).unwrap());
        let constant =
            stratified_bootstrap(&[vec![3.0; 4]], |x| mean_std(x).map(|m| m.0), 100, 1).unwrap();
        assert_eq!((constant.lo, constant.point, constant.hi), (3.0, 3.0, 3.0));
    }

    #[test]
    fn a_profile_counts_the_runs_above_each_threshold() {
        assert_eq!(
            performance_profile(&[10.0, 50.0, 90.0, 90.0], &[0.0, 50.0, 89.9, 100.0]),
            [1.0, 0.5, 0.5, 0.0]
        );
    }
}
