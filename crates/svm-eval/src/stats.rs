//! Order statistics over measured series, one definition for every report and benchmark.

/// The `q`-quantile (0 ≤ q ≤ 1) of an ascending series, nearest rank; NaN when empty.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q.clamp(0.0, 1.0)).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// `values` without NaNs and infinities, ascending.
pub fn sorted_finite(values: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// The 95 % Wilson score interval of `successes` out of `trials` (as fractions); `(0, 1)`
/// for no trials. Unlike the normal approximation it stays inside [0, 1] and is honest at
/// 0/n and n/n, which small evaluation cells often are.
pub fn wilson_95(successes: usize, trials: usize) -> (f64, f64) {
    if trials == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let n = trials as f64;
    let p = successes as f64 / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_published_values() {
        // 12/42 (the paper's open loop): 17.2 %–43.6 %.
        let (lo, hi) = wilson_95(12, 42);
        assert!(
            (lo - 0.1717).abs() < 0.001 && (hi - 0.4357).abs() < 0.001,
            "{lo} {hi}"
        );
        let (lo, hi) = wilson_95(10, 10);
        assert!((lo - 0.7225).abs() < 0.001 && hi > 0.9999, "{lo} {hi}");
        let (lo, hi) = wilson_95(0, 10);
        assert!(lo == 0.0 && (hi - 0.2775).abs() < 0.001, "{lo} {hi}");
        assert_eq!(wilson_95(0, 0), (0.0, 1.0));
    }

    #[test]
    fn percentiles_are_nearest_rank_and_empty_is_nan() {
        let v = sorted_finite(&[5.0, f64::NAN, 1.0, 3.0, 2.0, 4.0]);
        assert_eq!(v, [1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(percentile(&v, 0.5), 3.0);
        assert_eq!(percentile(&v, 0.99), 5.0);
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert!(percentile(&[], 0.5).is_nan());
    }
}
