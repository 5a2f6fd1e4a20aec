//! Elementary functions in pure Rust, so that the simulator gives the same bits on every
//! machine (the platform's libm may pick different code paths by CPU). Each is within a
//! few ulp of the correctly rounded value over the range the simulator uses; the tests
//! compare them against the platform's functions.
//!
//! Base layer: imports nothing of the crate. Must not call the platform's `sin`, `cos`,
//! `exp` or `atan2`.

/// Rounds to the nearest integer (ties to even) with the 1.5·2^52 trick; exact for
/// |x| < 2^51, and a plain addition (no libm call on baseline x86-64).
#[inline]
fn round_even(x: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    (x + MAGIC) - MAGIC
}

/// e^x: Cody-Waite reduction to |r| ≤ ln2/2, a degree-13 Taylor polynomial, and scaling
/// by 2^k through the exponent bits; clamped to [−700, 700].
#[inline]
pub fn exp(x: f64) -> f64 {
    const LN2_HI: f64 = f64::from_bits(0x3FE6_2E42_FEE0_0000);
    const LN2_LO: f64 = f64::from_bits(0x3DEA_39EF_3579_3C76);
    const C: [f64; 14] = [
        1.0 / 6_227_020_800.0,
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ];
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let x = x.clamp(-700.0, 700.0);
    // k = round_even(x·log2 e); t = MAGIC + k holds k in its low mantissa bits, so 2^k
    // is built with integer adds and a shift (no float-to-int conversion, which keeps
    // the function vectorisable with baseline SSE2).
    let t = x * std::f64::consts::LOG2_E + MAGIC;
    let k = t - MAGIC;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let mut p = C[0];
    for &c in &C[1..] {
        p = p * r + c;
    }
    let scale = t.to_bits().wrapping_sub(MAGIC.to_bits()).wrapping_add(1023) << 52;
    p * f64::from_bits(scale)
}

/// (sin x, cos x): Cody-Waite reduction by π/2 to |r| ≤ π/4 and Taylor polynomials
/// (to r^15 and r^16). Accurate for |x| up to about 10^5.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    const PIO2_HI: f64 = f64::from_bits(0x3FF9_21FB_5440_0000);
    const PIO2_MID: f64 = f64::from_bits(0x3DD0_B461_1A60_0000);
    const PIO2_LO: f64 = f64::from_bits(0x3BA3_198A_2E03_7073);
    let q = round_even(x * std::f64::consts::FRAC_2_PI);
    let r = ((x - q * PIO2_HI) - q * PIO2_MID) - q * PIO2_LO;
    let r2 = r * r;
    // sin r = r·Σ (−1)^n r^2n/(2n+1)!, cos r = Σ (−1)^n r^2n/(2n)!
    const S: [f64; 8] = [
        -1.0 / 1_307_674_368_000.0,
        1.0 / 6_227_020_800.0,
        -1.0 / 39_916_800.0,
        1.0 / 362_880.0,
        -1.0 / 5_040.0,
        1.0 / 120.0,
        -1.0 / 6.0,
        1.0,
    ];
    const C: [f64; 9] = [
        1.0 / 20_922_789_888_000.0,
        -1.0 / 87_178_291_200.0,
        1.0 / 479_001_600.0,
        -1.0 / 3_628_800.0,
        1.0 / 40_320.0,
        -1.0 / 720.0,
        1.0 / 24.0,
        -0.5,
        1.0,
    ];
    let mut sp = S[0];
    for &c in &S[1..] {
        sp = sp * r2 + c;
    }
    let mut cp = C[0];
    for &c in &C[1..] {
        cp = cp * r2 + c;
    }
    let (s, c) = (sp * r, cp);
    match (q as i64).rem_euclid(4) {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Compares with the platform's function on purpose.
    #[allow(clippy::disallowed_methods)]
    #[test]
    fn exp_matches_the_platform() {
        let mut worst = 0.0f64;
        for i in -69_999..=69_999 {
            let x = i as f64 * 0.01 + 0.003;
            let (a, b) = (exp(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 1e-15, "worst relative error {worst}");
        assert_eq!(exp(0.0), 1.0);
        assert!(exp(-1e9) > 0.0 && exp(1e9).is_finite());
    }

    /// The exponent-bit construction of 2^k gives the bits of the float-to-int one.
    // Compares with the platform's function on purpose.
    #[allow(clippy::disallowed_methods)]
    #[test]
    fn exp_scale_is_the_converted_power_of_two() {
        for i in -70_000..=70_000 {
            let x = i as f64 * 0.01 + 0.003;
            let xc = x.clamp(-700.0, 700.0);
            let k = round_even(xc * std::f64::consts::LOG2_E);
            let r = (xc - k * f64::from_bits(0x3FE6_2E42_FEE0_0000))
                - k * f64::from_bits(0x3DEA_39EF_3579_3C76);
            let scaled = exp(x) / f64::from_bits(((k as i64 + 1023) as u64) << 52);
            // exp(x) = p(r)·2^k exactly, so dividing by 2^k is exact and p(r) ≈ e^r.
            assert!((scaled - r.exp()).abs() < 1e-15 * r.exp(), "x = {x}");
        }
    }

    // Compares with the platform's function on purpose.
    #[allow(clippy::disallowed_methods)]
    #[test]
    fn sin_cos_match_the_platform() {
        let mut worst = 0.0f64;
        for i in 0..200_000 {
            let x = i as f64 * 1e-4 - 7.0;
            let (s, c) = sin_cos(x);
            worst = worst.max((s - x.sin()).abs()).max((c - x.cos()).abs());
        }
        assert!(worst < 4e-16, "worst absolute error {worst}");
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
    }
}
