//! Statistics of the report: quantiles (numpy's default linear interpolation), boxplot
//! summaries (Tukey whiskers) and the two-sided Mann-Whitney U test by the normal
//! approximation with tie and continuity correction (SciPy's
//! `mannwhitneyu(x, y, alternative='two-sided', method='asymptotic')`).
//!
//! Pure functions over slices; no state.

use std::f64::consts::{FRAC_1_SQRT_2, PI};

/// The `p`-quantile (`p` in [0, 1]) of `sorted` (ascending, non-empty) by linear
/// interpolation between order statistics: position `h = (n − 1)·p`, value
/// `x[⌊h⌋] + (h − ⌊h⌋)·(x[⌊h⌋+1] − x[⌊h⌋])`. This is Hyndman & Fan's type 7, numpy's
/// `percentile` default (`method='linear'`) and R's `quantile` default.
pub fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    assert!(!sorted.is_empty(), "quantile of no values");
    assert!((0.0..=1.0).contains(&p), "quantile {p} outside [0, 1]");
    let h = (sorted.len() - 1) as f64 * p;
    let lo = h.floor() as usize;
    let hi = (lo + 1).min(sorted.len() - 1);
    let frac = h - lo as f64;
    if frac == 0.0 {
        sorted[lo]
    } else {
        sorted[lo] + frac * (sorted[hi] - sorted[lo])
    }
}

/// `values` sorted ascending (by `f64::total_cmp`).
pub fn sorted(values: &[f64]) -> Vec<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

/// A boxplot summary of a sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Summary {
    /// Sample size (≥ 1).
    pub n: usize,
    /// Smallest value.
    pub min: f64,
    /// First quartile ([`quantile_sorted`] at 0.25).
    pub q1: f64,
    /// Median.
    pub median: f64,
    /// Third quartile (0.75).
    pub q3: f64,
    /// Largest value.
    pub max: f64,
    /// Arithmetic mean.
    pub mean: f64,
    /// Lower whisker: the smallest value ≥ q1 − 1.5·IQR (Tukey; matplotlib's default).
    pub whisker_low: f64,
    /// Upper whisker: the largest value ≤ q3 + 1.5·IQR.
    pub whisker_high: f64,
    /// Values outside the whiskers, ascending.
    pub outliers: Vec<f64>,
}

/// The boxplot summary of `values`, or `None` when there are none.
pub fn summarise(values: &[f64]) -> Option<Summary> {
    if values.is_empty() {
        return None;
    }
    let s = sorted(values);
    let q1 = quantile_sorted(&s, 0.25);
    let q3 = quantile_sorted(&s, 0.75);
    let iqr = q3 - q1;
    let (lo_fence, hi_fence) = (q1 - 1.5 * iqr, q3 + 1.5 * iqr);
    let inside: Vec<f64> = s
        .iter()
        .copied()
        .filter(|&x| x >= lo_fence && x <= hi_fence)
        .collect();
    Some(Summary {
        n: s.len(),
        min: s[0],
        q1,
        median: quantile_sorted(&s, 0.5),
        q3,
        max: s[s.len() - 1],
        mean: s.iter().sum::<f64>() / s.len() as f64,
        whisker_low: inside.first().copied().unwrap_or(q1),
        whisker_high: inside.last().copied().unwrap_or(q3),
        outliers: s
            .iter()
            .copied()
            .filter(|&x| x < lo_fence || x > hi_fence)
            .collect(),
    })
}

/// The result of a two-sided Mann-Whitney U test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MannWhitney {
    /// U of the first sample: `R₁ − n₁(n₁+1)/2` (SciPy's returned `statistic`).
    pub u: f64,
    /// The standardised statistic `(max(U₁, U₂) − n₁n₂/2 − 0.5) / σ` (−∞ when every value
    /// is tied, σ = 0).
    pub z: f64,
    /// Two-sided p-value `min(1, 2·(1 − Φ(z)))`.
    pub p: f64,
}

/// Average ranks (1-based) of `values`, and the tie term `Σ (t³ − t)` over groups of `t`
/// equal values.
fn ranks_and_ties(values: &[f64]) -> (Vec<f64>, f64) {
    let mut order: Vec<usize> = (0..values.len()).collect();
    order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
    let mut ranks = vec![0.0; values.len()];
    let mut ties = 0.0;
    let mut i = 0;
    while i < order.len() {
        let mut j = i + 1;
        while j < order.len() && values[order[j]] == values[order[i]] {
            j += 1;
        }
        // Positions i..j (0-based) share the mean of ranks i+1..=j.
        let r = (i + 1 + j) as f64 / 2.0;
        for &k in &order[i..j] {
            ranks[k] = r;
        }
        let t = (j - i) as f64;
        ties += t * t * t - t;
        i = j;
    }
    (ranks, ties)
}

/// Two-sided Mann-Whitney U test of `x` against `y` by the normal approximation with tie
/// correction and continuity correction, as SciPy's
/// `mannwhitneyu(x, y, alternative='two-sided', method='asymptotic')`:
/// `σ = √(n₁n₂/12 · ((n + 1) − Σ(t³ − t)/(n(n − 1))))`, `z = (max(U₁, U₂) − n₁n₂/2 − 0.5)/σ`,
/// `p = min(1, 2·Φ̄(z))`. `None` when either sample is empty.
pub fn mann_whitney_u(x: &[f64], y: &[f64]) -> Option<MannWhitney> {
    if x.is_empty() || y.is_empty() {
        return None;
    }
    let (n1, n2) = (x.len() as f64, y.len() as f64);
    let all: Vec<f64> = x.iter().chain(y).copied().collect();
    let (ranks, ties) = ranks_and_ties(&all);
    let r1: f64 = ranks[..x.len()].iter().sum();
    let u1 = r1 - n1 * (n1 + 1.0) / 2.0;
    let u2 = n1 * n2 - u1;
    let n = n1 + n2;
    let sigma = (n1 * n2 / 12.0 * ((n + 1.0) - ties / (n * (n - 1.0)))).sqrt();
    let z = (u1.max(u2) - n1 * n2 / 2.0 - 0.5) / sigma;
    let p = (2.0 * normal_sf(z)).clamp(0.0, 1.0);
    Some(MannWhitney { u: u1, z, p })
}

/// The Vargha–Delaney effect size Â12 of `x` over `y`: the probability that a value of
/// `x` exceeds one of `y`, ties counting one half, `U₁ / (n₁n₂)` with `U₁` the rank-sum
/// statistic of [`mann_whitney_u`] (SciPy's `mannwhitneyu(x, y).statistic / (n₁n₂)`).
/// 0.5 is no effect; `None` when either sample is empty.
pub fn vargha_delaney_a12(x: &[f64], y: &[f64]) -> Option<f64> {
    let r = mann_whitney_u(x, y)?;
    Some(r.u / (x.len() as f64 * y.len() as f64))
}

/// The smallest two-sided p-value [`mann_whitney_u`] can give samples of `na` and `nb`
/// values (complete separation); 1 when either is empty.
pub fn smallest_p(na: usize, nb: usize) -> f64 {
    let x: Vec<f64> = (0..na).map(|i| i as f64).collect();
    let y: Vec<f64> = (0..nb).map(|i| (na + i) as f64).collect();
    mann_whitney_u(&x, &y).map_or(1.0, |r| r.p)
}

/// The conventional reading of an Â12 (Vargha & Delaney 2000), symmetric about 0.5:
/// `large` from 0.71 (or up to 0.29), `medium` from 0.64, `small` from 0.56, else
/// `negligible`.
pub fn a12_magnitude(a: f64) -> &'static str {
    let d = a.max(1.0 - a);
    if d >= 0.71 {
        "large"
    } else if d >= 0.64 {
        "medium"
    } else if d >= 0.56 {
        "small"
    } else {
        "negligible"
    }
}

/// Holm's step-down adjusted p-values of a family of tests (in the input's order): sorted
/// ascending, the i-th (0-based) of m becomes `min(1, (m − i)·p)`, made non-decreasing;
/// compare each with α. Equal p-values keep their input order.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut out = vec![0.0; m];
    let mut running: f64 = 0.0;
    for (i, &k) in order.iter().enumerate() {
        let adj = ((m - i) as f64 * p[k]).min(1.0);
        running = running.max(adj);
        out[k] = running;
    }
    out
}

/// The result of a two-sided Wilcoxon signed-rank test of paired samples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wilcoxon {
    /// The sum of the ranks of the positive differences `x − y` (W₊).
    pub w_plus: f64,
    /// Pairs with a non-zero difference (the zeros are dropped).
    pub n: usize,
    /// The standardised statistic `(|W₊ − n(n+1)/4| − 0.5) / σ`.
    pub z: f64,
    /// Two-sided p-value `min(1, 2·Φ̄(z))`; 1 when no difference is non-zero.
    pub p: f64,
}

/// Two-sided Wilcoxon signed-rank test of the pairs `(x[i], y[i])` by the normal
/// approximation with tie and continuity correction, zero differences dropped, as SciPy's
/// `wilcoxon(x, y, zero_method='wilcox', correction=True, method='approx')`:
/// `σ = √(n(n+1)(2n+1)/24 − Σ(t³ − t)/48)` over the ranks of |x − y|. `None` when the
/// samples are empty or of different lengths.
pub fn wilcoxon_signed_rank(x: &[f64], y: &[f64]) -> Option<Wilcoxon> {
    if x.is_empty() || x.len() != y.len() {
        return None;
    }
    let d: Vec<f64> = x
        .iter()
        .zip(y)
        .map(|(a, b)| a - b)
        .filter(|&v| v != 0.0)
        .collect();
    let n = d.len();
    if n == 0 {
        return Some(Wilcoxon {
            w_plus: 0.0,
            n: 0,
            z: 0.0,
            p: 1.0,
        });
    }
    let abs: Vec<f64> = d.iter().map(|v| v.abs()).collect();
    let (ranks, ties) = ranks_and_ties(&abs);
    let w_plus: f64 = d
        .iter()
        .zip(&ranks)
        .filter(|(v, _)| **v > 0.0)
        .map(|(_, r)| r)
        .sum();
    let nf = n as f64;
    let mean = nf * (nf + 1.0) / 4.0;
    let sigma = (nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - ties / 48.0).sqrt();
    let z = ((w_plus - mean).abs() - 0.5).max(0.0) / sigma;
    let p = if sigma > 0.0 {
        (2.0 * normal_sf(z)).clamp(0.0, 1.0)
    } else {
        1.0
    };
    Some(Wilcoxon { w_plus, n, z, p })
}

/// The standard normal survival function `Φ̄(z) = P(Z > z) = erfc(z/√2)/2`.
pub fn normal_sf(z: f64) -> f64 {
    if z.is_nan() {
        return f64::NAN;
    }
    0.5 * erfc(z * FRAC_1_SQRT_2)
}

/// The complementary error function, to about 1e-15 relative error: for |x| < 2 from
/// the series `erf(x) = 2/√π · e^(−x²) · Σₙ 2ⁿ x^(2n+1) / (1·3·…·(2n+1))` (positive
/// terms, no cancellation), beyond from the continued fraction
/// `erfc(x) = e^(−x²)/√π · 1/(x + (1/2)/(x + 1/(x + (3/2)/(x + …))))` (modified Lentz).
pub fn erfc(x: f64) -> f64 {
    if x.is_nan() {
        return f64::NAN;
    }
    if x < 0.0 {
        return 2.0 - erfc(-x);
    }
    if x < 2.0 {
        return 1.0 - erf_series(x);
    }
    if x > 27.3 {
        return 0.0; // below the smallest subnormal
    }
    // Continued fraction erfc(x)·√π·e^(x²) = 1/(x+ (1/2)/(x+ (2/2)/(x+ (3/2)/(x+ …)))),
    // evaluated by the modified Lentz method.
    let tiny = 1e-300;
    let mut f = x;
    let mut c = x;
    let mut d = 0.0;
    for k in 1..500 {
        let a = k as f64 / 2.0;
        d = x + a * d;
        if d == 0.0 {
            d = tiny;
        }
        c = x + a / c;
        if c == 0.0 {
            c = tiny;
        }
        d = 1.0 / d;
        let delta = c * d;
        f *= delta;
        if (delta - 1.0).abs() < 1e-16 {
            break;
        }
    }
    gauss(x) / (f * PI.sqrt())
}

/// e^(−x²) from [`crate::fmath::exp`], which clamps its argument at −700: beyond that
/// (x ≤ 27.3 reaches −745) as the square of e^(−x²/2).
fn gauss(x: f64) -> f64 {
    let x2 = x * x;
    if x2 <= 700.0 {
        crate::fmath::exp(-x2)
    } else {
        let h = crate::fmath::exp(-0.5 * x2);
        h * h
    }
}

fn erf_series(x: f64) -> f64 {
    let x2 = x * x;
    let mut term = x;
    let mut sum = x;
    let mut k = 0.0;
    loop {
        k += 1.0;
        term *= 2.0 * x2 / (2.0 * k + 1.0);
        sum += term;
        if term <= sum * 1e-17 {
            break;
        }
    }
    2.0 / PI.sqrt() * crate::fmath::exp(-x2) * sum
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The example of SciPy's `mannwhitneyu` documentation (ages of male and female
    /// faculty): U = 17, asymptotic p = 0.11134688653314041.
    #[test]
    fn mann_whitney_matches_scipys_published_example() {
        let r = mann_whitney_u(&[19.0, 22.0, 16.0, 29.0, 24.0], &[20.0, 11.0, 17.0, 12.0]).unwrap();
        assert_eq!(r.u, 17.0);
        assert!((r.p - 0.11134688653314041).abs() < 1e-12, "{}", r.p);
        // Swapping the samples swaps U₁ and U₂; the two-sided p is the same.
        let s = mann_whitney_u(&[20.0, 11.0, 17.0, 12.0], &[19.0, 22.0, 16.0, 29.0, 24.0]).unwrap();
        assert_eq!(s.u, 3.0);
        assert!((s.p - r.p).abs() < 1e-15);
    }

    /// Cases with ties; expected values from SciPy 1.17.1,
    /// `scipy.stats.mannwhitneyu(x, y, method='asymptotic')` (statistic, pvalue).
    #[test]
    fn mann_whitney_with_ties_matches_scipy() {
        let fit = [0.04, 0.04, 0.04, 0.38, 0.04, 0.04, 0.38, 0.04, 0.04, 0.04];
        let dd = [0.9, 0.85, 0.04, 0.88, 0.91, 0.87, 0.38, 0.89, 0.9, 0.86];
        let cases: [(&[f64], &[f64], f64, f64); 5] = [
            (
                &[1.0, 2.0, 2.0, 3.0, 3.0, 3.0],
                &[2.0, 3.0, 3.0, 4.0, 4.0, 5.0, 5.0],
                7.0,
                0.04535219143280889,
            ),
            (
                &[1.0, 1.0, 2.0],
                &[1.0, 2.0, 2.0, 2.0],
                3.5,
                0.4142161782425252,
            ),
            (&fit, &dd, 7.0, 0.000737564599712882),
            (&[1.0, 2.0, 3.0], &[4.0, 5.0, 6.0], 0.0, 0.08085559837005224),
            (&[3.0], &[1.0], 1.0, 1.0),
        ];
        for (x, y, u, p) in cases {
            let r = mann_whitney_u(x, y).unwrap();
            assert_eq!(r.u, u, "{x:?} {y:?}");
            assert!(
                (r.p - p).abs() < 1e-12,
                "{x:?} {y:?}: p {} expected {p}",
                r.p
            );
        }
    }

    /// The tie-corrected variance written out by hand for one case: x = [1, 1, 2],
    /// y = [1, 2, 2, 2]. Ranks: the three 1s share 2, the four 2s share 5.5; R₁ = 2+2+5.5
    /// = 9.5, U₁ = 9.5 − 6 = 3.5, U₂ = 8.5; tie term = (27−3) + (64−4) = 84;
    /// σ² = 12/12·(8 − 84/42) = 6; z = (8.5 − 6 − 0.5)/√6.
    #[test]
    fn mann_whitney_tie_correction_by_hand() {
        let r = mann_whitney_u(&[1.0, 1.0, 2.0], &[1.0, 2.0, 2.0, 2.0]).unwrap();
        let z = 2.0 / 6f64.sqrt();
        assert!((r.z - z).abs() < 1e-15);
        assert!((r.p - 2.0 * normal_sf(z)).abs() < 1e-15);
    }

    #[test]
    fn all_tied_gives_p_one_and_empty_gives_none() {
        let r = mann_whitney_u(&[0.5, 0.5, 0.5], &[0.5, 0.5]).unwrap();
        assert_eq!((r.u, r.p), (3.0, 1.0));
        assert_eq!(r.z, f64::NEG_INFINITY);
        assert!(mann_whitney_u(&[], &[1.0]).is_none());
        assert!(mann_whitney_u(&[1.0], &[]).is_none());
    }

    #[test]
    fn wilcoxon_signed_rank_by_hand() {
        // Ten positive differences: W₊ = 55, mean 27.5, σ = √96.25, z = 27/σ = 2.7521,
        // p = 0.00592 (SciPy `wilcoxon(x, y, correction=True, method='approx')`).
        let x: Vec<f64> = (1..=10).map(f64::from).collect();
        let y = vec![0.0; 10];
        let r = wilcoxon_signed_rank(&x, &y).unwrap();
        assert_eq!((r.w_plus, r.n), (55.0, 10));
        assert!((r.z - 27.0 / 96.25f64.sqrt()).abs() < 1e-12);
        assert!((r.p - 0.005922).abs() < 5e-6, "{}", r.p);
        // Symmetric: the same p the other way round, W₊ then 0.
        let s = wilcoxon_signed_rank(&y, &x).unwrap();
        assert_eq!(s.w_plus, 0.0);
        assert_eq!(s.p, r.p);
        // A zero dropped and two tied pairs: |d| = 1, 1, 2, 2, 3 ranked 1.5, 1.5, 3.5,
        // 3.5, 5; W₊ = 13.5 of n = 5, σ = √(13.75 − 12/48), z = (6 − 0.5)/σ.
        let x = [5.0, 1.0, 0.0, 2.0, 2.0, 3.0];
        let y = [5.0, 0.0, 1.0, 0.0, 0.0, 0.0];
        let r = wilcoxon_signed_rank(&x, &y).unwrap();
        assert_eq!((r.w_plus, r.n), (13.5, 5));
        let z = 5.5 / 13.5f64.sqrt();
        assert!((r.z - z).abs() < 1e-12);
        assert!((r.p - 2.0 * normal_sf(z)).abs() < 1e-15);
        assert!((r.p - 0.13441).abs() < 1e-4, "{}", r.p);
        // Nothing differs: p = 1; mismatched or empty samples: no test.
        assert_eq!(
            wilcoxon_signed_rank(&[1.0, 2.0], &[1.0, 2.0]).unwrap().p,
            1.0
        );
        assert!(wilcoxon_signed_rank(&[1.0], &[1.0, 2.0]).is_none());
        assert!(wilcoxon_signed_rank(&[], &[]).is_none());
    }

    /// `scipy.stats.norm.sf(z)` (SciPy 1.17.1).
    #[test]
    fn normal_sf_matches_scipy() {
        let cases = [
            (0.0, 0.5),
            (0.5, 0.3085375387259869),
            (0.7072, 0.2397210992833454),
            (1.0, 0.15865525393145707),
            (1.5, 0.06680720126885807),
            (1.96, 0.024997895148220435),
            (2.5, 0.006209665325776132),
            (3.0, 0.0013498980316300933),
            (5.0, 2.866515718791933e-07),
            (8.0, 6.22096057427174e-16),
            (10.0, 7.61985302416047e-24),
            (20.0, 2.7536241186061556e-89),
            (-1.0, 0.8413447460685429),
            (-3.0, 0.9986501019683699),
        ];
        for (z, want) in cases {
            let got = normal_sf(z);
            assert!(
                ((got - want) / want).abs() < 1e-13,
                "sf({z}) = {got:e}, expected {want:e}"
            );
        }
        assert_eq!(normal_sf(f64::NEG_INFINITY), 1.0);
        assert_eq!(normal_sf(f64::INFINITY), 0.0);
    }

    /// numpy.percentile(v, [25, 50, 75]) (default method 'linear').
    #[test]
    fn quartiles_match_numpys_linear_method() {
        let cases: [(&[f64], [f64; 3]); 4] = [
            (&[1.0, 2.0, 3.0, 4.0], [1.75, 2.5, 3.25]),
            (&[7.0, 1.0, 3.0, 10.0, 2.0], [2.0, 3.0, 7.0]),
            (&[5.0], [5.0, 5.0, 5.0]),
            (&[0.1, 0.4], [0.175, 0.25, 0.325]),
        ];
        for (v, [q1, m, q3]) in cases {
            let s = summarise(v).unwrap();
            for (got, want) in [(s.q1, q1), (s.median, m), (s.q3, q3)] {
                assert!((got - want).abs() < 1e-15, "{v:?}: {got} expected {want}");
            }
        }
        assert!(summarise(&[]).is_none());
    }

    #[test]
    fn whiskers_stop_at_the_last_value_inside_the_fences() {
        // q1 = 2.75, q3 = 6.25 (linear), IQR 3.5, fences −2.5 and 11.5: 100 is an outlier.
        let s = summarise(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 100.0]).unwrap();
        assert_eq!((s.q1, s.median, s.q3), (2.75, 4.5, 6.25));
        assert_eq!((s.whisker_low, s.whisker_high), (1.0, 7.0));
        assert_eq!(s.outliers, vec![100.0]);
        assert_eq!((s.min, s.max, s.n), (1.0, 100.0, 8));
    }

    #[test]
    fn a12_and_holm_by_hand() {
        // x all above y: Â12 1; y all above: 0; ties count half.
        assert_eq!(vargha_delaney_a12(&[3.0, 4.0], &[1.0, 2.0]), Some(1.0));
        assert_eq!(vargha_delaney_a12(&[1.0, 2.0], &[3.0, 4.0]), Some(0.0));
        assert_eq!(vargha_delaney_a12(&[1.0, 2.0], &[1.0, 2.0]), Some(0.5));
        // P(x > y) over the 6 pairs of [1, 3, 5] × [2, 4]: (3,2), (5,2), (5,4) = 3/6.
        assert_eq!(vargha_delaney_a12(&[1.0, 3.0, 5.0], &[2.0, 4.0]), Some(0.5));
        assert_eq!(vargha_delaney_a12(&[], &[1.0]), None);
        assert_eq!(a12_magnitude(0.5), "negligible");
        assert_eq!(a12_magnitude(0.56), "small");
        assert_eq!(a12_magnitude(0.36), "medium");
        assert_eq!(a12_magnitude(0.71), "large");
        assert_eq!(a12_magnitude(0.0), "large");
        // Holm: 0.01, 0.04, 0.03 → sorted 0.01·3, 0.03·2, 0.04·1 → 0.03, 0.06, 0.06 (monotone).
        let h = holm(&[0.01, 0.04, 0.03]);
        let want = [0.03, 0.06, 0.06];
        for (a, b) in h.iter().zip(want) {
            assert!((a - b).abs() < 1e-15, "{h:?}");
        }
        assert_eq!(holm(&[0.5, 0.9]), [1.0, 1.0]);
        assert!(holm(&[]).is_empty());
    }
}
