//! exp(x) for x ≤ 0: the exponential of the duals' log-sum-exp terms exp(ℓ − m), whose arguments
//! are shifted by their maximum and so never positive.
//!
//! Why a hand-written exponential: `f64::exp` is a call into the C library, opaque to the
//! compiler, so a loop over it is never vectorised. This is straight-line arithmetic (no calls,
//! no branches, no float-to-integer conversion), which the compiler can vectorise. The method is
//! the textbook one: Cody–Waite range reduction x = k ln 2 + r with |r| ≤ ln 2 / 2 (ln 2 split in
//! two parts so that k · `LN2_HI` is exact), exp(r) by its Taylor polynomial of degree 13 in
//! Horner form (truncation error < 4e-18 relative), and 2^k built from the exponent bits, applied
//! as two factors so that subnormal results round correctly.
//!
//! Accuracy: relative error below 2e-16 (about one unit in the last place) over [−708, 0]; below
//! that the results are subnormal and underflow to 0 from about −745 on, as `f64::exp` does; x = −∞
//! gives 0 and x = 0 gives 1 exactly (the tests compare with `f64::exp`).
//!
//! The framework's E-step has an exponential of its own, evaluated lane by lane with fused
//! multiply–adds and flushing to 0 below −708; its results differ from these in the last bits.
//! This one is kept exactly as it is, so that the REPS and HiREPS weights stay bit for bit the same
//! (RL runs amplify last-bit differences).

const LOG2E: f64 = std::f64::consts::LOG2_E;
// ln 2 split so that k · LN2_HI is exact for |k| < 2^11 (Cody–Waite).
const LN2_HI: f64 = 0.693_147_180_369_123_8;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
// 1.5 · 2^52: adding and subtracting it rounds to the nearest integer.
const ROUND: f64 = 6_755_399_441_055_744.0;

/// 2^j for an integer-valued j in [−1022, 1023], from the exponent bits: the low bits of the
/// mantissa of 1.5 · 2^52 + 1023 + j hold 1023 + j, and shifting them into the exponent field
/// needs no float-to-integer conversion (which would stop vectorisation).
#[inline(always)]
fn pow2(j: f64) -> f64 {
    f64::from_bits((j + (1023.0 + ROUND)).to_bits() << 52)
}

/// exp(x) for x ≤ 0 (x > 0 is clamped to 0 and gives 1; NaN must not be passed).
#[inline(always)]
pub fn exp_neg(x: f64) -> f64 {
    let x = x.clamp(-746.0, 0.0);
    let k = (x * LOG2E + ROUND) - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    // Taylor series of exp(r) to degree 13, Horner form.
    let mut p = 1.0 / 6_227_020_800.0;
    p = p * r + 1.0 / 479_001_600.0;
    p = p * r + 1.0 / 39_916_800.0;
    p = p * r + 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    // 2^k as 2^h · 2^(k−h), h = round(k/2): both factors are normal for k ≥ −1076.
    let h = ((k * 0.5) + ROUND) - ROUND;
    p * pow2(h) * pow2(k - h)
}

/// exp(x) for x ≤ 0 of every entry of `xs`, in place: [`exp_neg`] entry by entry, with the same
/// bits, run four entries per AVX2 instruction where the CPU has AVX2 (the loop compiled for
/// AVX2, without FMA, so every entry takes the same IEEE operations as the scalar path).
pub fn exp_neg_in_place(xs: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2, checked on the line above.
        #[allow(unsafe_code)]
        unsafe {
            exp_neg_in_place_avx2(xs)
        };
        return;
    }
    exp_neg_in_place_portable(xs);
}

#[inline(always)]
fn exp_neg_in_place_portable(xs: &mut [f64]) {
    for x in xs.iter_mut() {
        *x = exp_neg(*x);
    }
}

/// # Safety
/// The CPU must have AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(unsafe_code)]
unsafe fn exp_neg_in_place_avx2(xs: &mut [f64]) {
    exp_neg_in_place_portable(xs);
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The slice version (AVX2 where the CPU has it) gives the bits of the scalar one, over the
    /// whole range, the underflow and a length that is not a multiple of the vector width.
    #[test]
    fn the_slice_version_has_the_scalar_bits() {
        let mut xs: Vec<f64> = (0..20_003).map(|i| -(i as f64) * 0.0373).collect();
        xs.extend([0.0, -0.0, -1e-300, -745.5, -746.0, -1e10, f64::NEG_INFINITY]);
        let want: Vec<u64> = xs.iter().map(|x| exp_neg(*x).to_bits()).collect();
        exp_neg_in_place(&mut xs);
        let got: Vec<u64> = xs.iter().map(|x| x.to_bits()).collect();
        assert_eq!(got, want);
    }

    #[test]
    fn matches_the_library_exp() {
        let mut worst: f64 = 0.0;
        let mut x = -708.0;
        while x <= 0.0 {
            let (a, b) = (exp_neg(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
            x += 0.0137;
        }
        assert!(worst < 4e-16, "worst relative error {worst:e}");
        for x in [
            0.0,
            -1e-300,
            -0.5 * std::f64::consts::LN_2,
            -1.0,
            -30.0,
            -700.0,
        ] {
            let (a, b) = (exp_neg(x), x.exp());
            assert!(((a - b) / b).abs() < 4e-16, "{x}: {a} vs {b}");
        }
    }

    #[test]
    fn underflows_like_the_library_exp() {
        for x in [-709.0, -720.0, -740.0, -744.0, -745.0] {
            let (a, b) = (exp_neg(x), x.exp());
            assert!(
                (a - b).abs() <= 2.0 * f64::from_bits(1) + 1e-15 * b,
                "{x}: {a:e} vs {b:e}"
            );
        }
        assert_eq!(exp_neg(-746.0), 0.0);
        assert_eq!(exp_neg(-1e10), 0.0);
        assert_eq!(exp_neg(f64::NEG_INFINITY), 0.0);
        assert_eq!(exp_neg(0.0), 1.0);
    }
}
