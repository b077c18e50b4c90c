//! Statistics over seeds in the manner of rliable (Agarwal et al., 2021): mean, median and the
//! interquartile mean with stratified-bootstrap percentile intervals, and the probability of
//! improvement. Resampling draws with `rand` from a seeded ChaCha generator, so a report is
//! reproducible.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// A point estimate with a two-sided percentile interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Interval {
    /// The point estimate: the statistic computed on all the data, not resampled.
    pub estimate: f64,
    /// Lower bound (2.5 % bootstrap quantile); NaN when a stratum is empty.
    pub low: f64,
    /// Upper bound (97.5 % bootstrap quantile); NaN when a stratum is empty.
    pub high: f64,
}

/// The arithmetic mean; 0 for an empty slice.
pub fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len().max(1) as f64
}

fn sorted(xs: &[f64]) -> Vec<f64> {
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

/// The median (mean of the two middle values for an even count); NaN for an empty slice.
pub fn median(xs: &[f64]) -> f64 {
    let v = sorted(xs);
    match v.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => v[n / 2],
        n => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The interquartile mean: the mean of the middle half, cutting ⌊n/4⌋ values from each end
/// (SciPy's `trim_mean(x, 0.25)`, what rliable uses).
pub fn iqm(xs: &[f64]) -> f64 {
    let v = sorted(xs);
    let cut = v.len() / 4;
    mean(&v[cut..v.len() - cut])
}

/// The `q`-quantile (0 ≤ q ≤ 1) of sorted values, linear between order statistics.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let pos = q * (sorted.len() - 1) as f64;
    let (i, f) = (pos.floor() as usize, pos - pos.floor());
    let j = (i + 1).min(sorted.len() - 1);
    sorted[i] * (1.0 - f) + sorted[j] * f
}

/// Resamples each stratum (a task's seeds) with replacement, keeping its size.
fn resample(strata: &[Vec<f64>], rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    strata
        .iter()
        .map(|s| (0..s.len()).map(|_| s[rng.gen_range(0..s.len())]).collect())
        .collect()
}

/// `stat` of the pooled strata with a 95 % stratified-bootstrap percentile interval over
/// `reps` resamples.
pub fn stratified_bootstrap(
    strata: &[Vec<f64>],
    stat: &dyn Fn(&[f64]) -> f64,
    reps: usize,
    seed: u64,
) -> Interval {
    let pooled: Vec<f64> = strata.iter().flatten().copied().collect();
    let estimate = stat(&pooled);
    if pooled.is_empty() || strata.iter().any(|s| s.is_empty()) {
        return Interval {
            estimate,
            low: f64::NAN,
            high: f64::NAN,
        };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let stats = (0..reps.max(1)).map(|_| stat(&resample(strata, &mut rng).concat()));
    percentile_interval(estimate, stats)
}

/// The estimate with the 2.5 % and 97.5 % quantiles of its bootstrap replicates.
fn percentile_interval(estimate: f64, replicates: impl Iterator<Item = f64>) -> Interval {
    let stats = sorted(&replicates.collect::<Vec<_>>());
    Interval {
        estimate,
        low: quantile(&stats, 0.025),
        high: quantile(&stats, 0.975),
    }
}

/// P(X > Y) + ½ P(X = Y) over all pairs (the Mann–Whitney statistic over n·m).
pub fn probability_of_improvement(x: &[f64], y: &[f64]) -> f64 {
    if x.is_empty() || y.is_empty() {
        return f64::NAN;
    }
    let wins: f64 = x
        .iter()
        .flat_map(|a| {
            y.iter().map(move |b| match a.partial_cmp(b) {
                Some(std::cmp::Ordering::Greater) => 1.0,
                Some(std::cmp::Ordering::Equal) => 0.5,
                _ => 0.0,
            })
        })
        .sum();
    wins / (x.len() * y.len()) as f64
}

/// The mean over strata (tasks) of P(X > Y), with a 95 % interval from resampling both
/// methods' runs within each stratum.
pub fn probability_of_improvement_interval(
    x: &[Vec<f64>],
    y: &[Vec<f64>],
    reps: usize,
    seed: u64,
) -> Interval {
    let poi = |x: &[Vec<f64>], y: &[Vec<f64>]| {
        mean(
            &x.iter()
                .zip(y)
                .map(|(a, b)| probability_of_improvement(a, b))
                .collect::<Vec<_>>(),
        )
    };
    let estimate = poi(x, y);
    if x.iter().chain(y).any(|s| s.is_empty()) {
        return Interval {
            estimate,
            low: f64::NAN,
            high: f64::NAN,
        };
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let stats = (0..reps.max(1)).map(|_| poi(&resample(x, &mut rng), &resample(y, &mut rng)));
    percentile_interval(estimate, stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_estimates_match_hand_computed_values() {
        let x = [5.0, 1.0, 4.0, 2.0, 3.0, 100.0, 0.0, 6.0];
        assert_eq!(mean(&[1.0, 2.0, 6.0]), 3.0);
        assert_eq!(median(&x), 3.5);
        // Sorted 0 1 2 3 4 5 6 100; cut 2 each side: mean(2, 3, 4, 5).
        assert_eq!(iqm(&x), 3.5);
        assert_eq!(iqm(&[7.0]), 7.0);
        assert_eq!(probability_of_improvement(&[2.0, 3.0], &[1.0, 3.0]), 0.625);
    }

    #[test]
    fn the_bootstrap_interval_covers_the_estimate_and_shrinks_with_more_seeds() {
        let few: Vec<f64> = (0..5).map(|i| i as f64).collect();
        let many: Vec<f64> = (0..80).map(|i| (i % 5) as f64).collect();
        let a = stratified_bootstrap(&[few], &mean, 2000, 1);
        let b = stratified_bootstrap(&[many], &mean, 2000, 1);
        assert!(a.low <= a.estimate && a.estimate <= a.high, "{a:?}");
        assert!(b.high - b.low < 0.5 * (a.high - a.low), "{a:?} {b:?}");
        // A constant sample has a zero-width interval; strata are resampled separately.
        let c = stratified_bootstrap(&[vec![2.0; 4], vec![4.0; 4]], &mean, 500, 2);
        assert_eq!((c.low, c.estimate, c.high), (3.0, 3.0, 3.0));
        let empty = probability_of_improvement_interval(&[vec![1.0]], &[vec![]], 10, 4);
        assert!(empty.low.is_nan() && empty.high.is_nan());
        let p = probability_of_improvement_interval(&[vec![2.0, 3.0]], &[vec![0.0, 1.0]], 500, 3);
        assert_eq!((p.estimate, p.low, p.high), (1.0, 1.0, 1.0));
    }
}
