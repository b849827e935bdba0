//! Small statistical helpers for the conformance checks: thresholds are derived from the sample
//! size and a fixed significance, never tuned to a particular implementation.

/// The standard-normal quantile of the kit's two-sided tests: |z| > 5 has probability 5.7e-7.
pub const Z: f64 = 5.0;

/// The upper-tail normal quantile for the chi-square tests: P(N(0,1) > 4.753) = 1e-6.
pub const Z_CHI2: f64 = 4.753;

/// The 1 − 1e-6 quantile of χ²_df by the Wilson–Hilferty approximation,
/// df · (1 − 2/(9 df) + z √(2/(9 df)))³ with z = [`Z_CHI2`]. At this level it errs on the safe
/// side: 15 % above the exact quantile for df = 1, 2.3 % for df = 10, under 0.4 % for df ≥ 50.
pub fn chi_square_quantile(df: usize) -> f64 {
    let k = df.max(1) as f64;
    let a = 2.0 / (9.0 * k);
    k * (1.0 - a + Z_CHI2 * a.sqrt()).powi(3)
}

/// Pearson's χ² statistic of `counts` against the probabilities `probs` (summing to 1) for
/// `draws` draws. Cells with an expected count below 5 are pooled into one cell. Returns the
/// statistic and its degrees of freedom (cells − 1), or `None` when fewer than two cells remain.
pub fn pearson_chi_square(counts: &[usize], probs: &[f64], draws: usize) -> Option<(f64, usize)> {
    let n = draws as f64;
    let mut cells: Vec<(f64, f64)> = Vec::new();
    let (mut pooled_obs, mut pooled_exp) = (0.0, 0.0);
    for (c, p) in counts.iter().zip(probs) {
        let e = p * n;
        if e >= 5.0 {
            cells.push((*c as f64, e));
        } else {
            pooled_obs += *c as f64;
            pooled_exp += e;
        }
    }
    if pooled_exp > 0.0 || pooled_obs > 0.0 {
        cells.push((pooled_obs, pooled_exp));
    }
    if cells.len() < 2 {
        return None;
    }
    let mut x2 = 0.0;
    for (o, e) in &cells {
        if *e > 0.0 {
            x2 += (o - e) * (o - e) / e;
        } else if *o > 0.0 {
            return Some((f64::INFINITY, cells.len() - 1));
        }
    }
    Some((x2, cells.len() - 1))
}

/// Mean and standard error of the mean.
pub fn mean_se(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0).max(1.0);
    (mean, (var / n).sqrt())
}

/// The largest Kullback–Leibler divergence E_x KL(p_true ‖ p_fit) that a maximum-likelihood fit
/// of `parameters` free parameters to `samples` samples should show: asymptotically
/// 2N · KL ~ χ²_p, so the bound is (p + Z √(2p)) / (2N) (the mean plus [`Z`] standard deviations).
/// `parameters` may over-count (a redundant parameterisation), which only loosens the bound.
pub fn kl_bound(parameters: usize, samples: usize) -> f64 {
    let p = parameters as f64;
    (p + Z * (2.0 * p).sqrt()) / (2.0 * samples.max(1) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_hilferty_matches_tabulated_quantiles() {
        // Exact χ² upper 1e-6 quantiles (series for the regularised incomplete gamma function,
        // bisection): df 1 → 23.928, df 10 → 46.863, df 50 → 112.608, df 100 → 182.127.
        for (df, exact) in [(1, 23.928), (10, 46.863), (50, 112.608), (100, 182.127)] {
            let q = chi_square_quantile(df);
            assert!(q >= exact && q <= 1.16 * exact, "df {df}: {q} vs {exact}");
        }
    }

    #[test]
    fn pearson_pools_small_cells() {
        let (x2, df) = pearson_chi_square(&[50, 50, 0], &[0.5, 0.5, 0.0], 100).unwrap();
        assert_eq!(df, 1);
        assert!(x2.abs() < 1e-12);
        let (x2, _) = pearson_chi_square(&[100, 0], &[0.5, 0.5], 100).unwrap();
        assert!((x2 - 100.0).abs() < 1e-9);
    }
}
