//! Element-wise exp and ln over slices, written so that the compiler turns the loops into vector
//! code, for the multinomial-logit fits ([`crate::glm`]): one Newton step needs an exponential per
//! sample and class and a logarithm per sample, and the C library's scalar `exp`/`ln` calls were
//! a large share of the M-step.
//!
//! Determinism: each value is computed by the same sequence of IEEE additions, multiplications,
//! divisions and bit manipulations whether the compiler puts it in a vector lane or in the scalar
//! remainder loop (no fused multiply–add, no reassociation), so the bits depend neither on the
//! slice length, nor on the thread, nor on the CPU's vector width. (The library functions differ
//! from these in the last bit; these are not meant to agree with them bit for bit.)
//!
//! Accuracy, tested against `f64::exp` and `f64::ln`: relative error below 1e-15 (a few units in
//! the last place) on the stated domains.
//!
//! [`avx2_method`] compiles a method's loops a second time for AVX2 (four lanes where the baseline
//! has SSE2's two) and runs that copy where the CPU has AVX2. FMA is not enabled, so every value
//! still takes the same IEEE operations, and the bits do not depend on which copy ran.

/// `avx2_method!(fn name / name_avx2(&mut self, a: A, ...) -> R = body;)` (or `&self`) defines
/// `name`, which runs the `#[inline(always)]` method `body` compiled for AVX2 (the copy
/// `name_avx2`) when the CPU has it, and as compiled for the baseline otherwise (see the module's
/// note on determinism).
macro_rules! avx2_method {
    (@impl $(#[$meta:meta])* fn $name:ident / $avx2:ident ($($recv:tt)+) $s:ident ($($arg:ident : $ty:ty),*) -> $ret:ty = $body:ident) => {
        $(#[$meta])*
        fn $name($($recv)+, $($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU has AVX2, checked on the line above.
                #[allow(unsafe_code)]
                return unsafe { $s.$avx2($($arg),*) };
            }
            $s.$body($($arg),*)
        }

        /// The method's body compiled for AVX2.
        ///
        /// # Safety
        /// The CPU must have AVX2.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        #[allow(unsafe_code)]
        unsafe fn $avx2($($recv)+, $($arg: $ty),*) -> $ret {
            $s.$body($($arg),*)
        }
    };
    ($(#[$meta:meta])* fn $name:ident / $avx2:ident (&mut $s:ident $(, $arg:ident : $ty:ty)*) -> $ret:ty = $body:ident;) => {
        avx2_method!(@impl $(#[$meta])* fn $name / $avx2 (&mut $s) $s ($($arg: $ty),*) -> $ret = $body);
    };
    ($(#[$meta:meta])* fn $name:ident / $avx2:ident (&$s:ident $(, $arg:ident : $ty:ty)*) -> $ret:ty = $body:ident;) => {
        avx2_method!(@impl $(#[$meta])* fn $name / $avx2 (&$s) $s ($($arg: $ty),*) -> $ret = $body);
    };
}
pub(crate) use avx2_method;

const LOG2E: f64 = std::f64::consts::LOG2_E;
/// ln 2 split so that k · LN2_HI is exact for integers |k| < 2^11 (Cody–Waite reduction).
const LN2_HI: f64 = 0.693_147_180_369_123_8;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
/// 1.5 · 2^52: adding it rounds a number of magnitude below 2^51 to an integer, which then sits
/// in the low bits of the sum's mantissa.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// Below this argument exp returns 0 instead of a subnormal number (e^−708 ≈ 3e−308).
const EXP_FLOOR: f64 = -708.0;
/// Arguments above this are read as it (e^709 ≈ 8e307 < f64::MAX).
const EXP_CEILING: f64 = 709.0;
const MANTISSA_BITS: u64 = (1 << 52) - 1;
const ONE_BITS: u64 = 0x3ff << 52;

/// 1/i!, i = 0..=13: the Taylor coefficients of exp.
const EXP_COEFFICIENTS: [f64; 14] = [
    1.0,
    1.0,
    0.5,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5_040.0,
    1.0 / 40_320.0,
    1.0 / 362_880.0,
    1.0 / 3_628_800.0,
    1.0 / 39_916_800.0,
    1.0 / 479_001_600.0,
    1.0 / 6_227_020_800.0,
];

/// exp(x) for x ≤ 709: x = k ln 2 + r with |r| ≤ ln 2 / 2, the degree-13 Taylor polynomial of
/// e^r (truncation error below 1e-17 relative) and 2^k from the exponent bits. Below −708 the
/// result is 0 instead of a subnormal number; arguments above 709 are read as 709. NaN gives 0.
#[inline(always)]
pub fn exp_clamped(x: f64) -> f64 {
    let keep = x > EXP_FLOOR;
    let x = if x > EXP_FLOOR { x } else { EXP_FLOOR };
    let x = if x < EXP_CEILING { x } else { EXP_CEILING };
    // k ∈ [−1022, 1023], an integer held as a float.
    let k = (x * LOG2E + ROUND) - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let mut p = EXP_COEFFICIENTS[13];
    for c in EXP_COEFFICIENTS[..13].iter().rev() {
        p = p * r + c;
    }
    // k + 1023 ∈ [1, 2046] in the low bits of ROUND + k + 1023: the biased exponent of 2^k.
    let biased = (k + (1023.0 + ROUND)).to_bits() - ROUND.to_bits();
    let scaled = p * f64::from_bits(biased << 52);
    if keep { scaled } else { 0.0 }
}

/// ln(x) for a positive normal finite x: x = 2^e m with m ∈ [√½, √2), and
/// ln m = 2 atanh f = 2 (f + f³/3 + … + f¹⁹/19), f = (m − 1)/(m + 1), |f| ≤ 0.172 (truncation
/// error below 1e-16 relative). Other arguments give unspecified finite or NaN values.
#[inline(always)]
pub fn ln_positive(x: f64) -> f64 {
    let bits = x.to_bits();
    // The biased exponent as a float: it sits in the low bits of ROUND's mantissa.
    let biased = f64::from_bits(ROUND.to_bits() + (bits >> 52)) - ROUND;
    let m = f64::from_bits((bits & MANTISSA_BITS) | ONE_BITS);
    let high = m > std::f64::consts::SQRT_2;
    let m = if high { m * 0.5 } else { m };
    let e = biased - if high { 1022.0 } else { 1023.0 };
    let f = (m - 1.0) / (m + 1.0);
    let f2 = f * f;
    let mut s = 1.0 / 19.0;
    for i in (0..9).rev() {
        s = s * f2 + 1.0 / (2 * i + 1) as f64;
    }
    let ln_m = 2.0 * f * s;
    e * LN2_HI + (ln_m + e * LN2_LO)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn relative(a: f64, b: f64) -> f64 {
        if b == 0.0 {
            a.abs()
        } else {
            ((a - b) / b).abs()
        }
    }

    #[test]
    fn exp_matches_the_library_exp_on_its_domain() {
        let mut worst: f64 = 0.0;
        let mut x = -707.999;
        while x <= 709.0 {
            worst = worst.max(relative(exp_clamped(x), x.exp()));
            x += 0.000_913;
        }
        for x in [
            -1e-300,
            -1e-17,
            1e-17,
            -1e-9,
            -0.5 * std::f64::consts::LN_2,
            -1.0,
            1.0,
            709.0,
        ] {
            worst = worst.max(relative(exp_clamped(x), x.exp()));
        }
        assert!(worst < 1e-15, "worst relative error {worst:e}");
        assert_eq!(exp_clamped(0.0), 1.0);
        assert_eq!(exp_clamped(-0.0), 1.0);
        assert_eq!(exp_clamped(1e300), exp_clamped(709.0));
        assert!(exp_clamped(f64::INFINITY).is_finite());
        for x in [-708.0, -708.5, -745.0, -1e300, f64::NEG_INFINITY, f64::NAN] {
            assert_eq!(exp_clamped(x), 0.0, "{x}");
        }
    }

    #[test]
    fn ln_matches_the_library_ln_on_positive_normal_numbers() {
        let mut worst: f64 = 0.0;
        let mut x = f64::MIN_POSITIVE;
        while x < 1e300 {
            worst = worst.max(relative(ln_positive(x), x.ln()));
            x *= 1.000_37;
        }
        let mut x = 0.5;
        while x < 4.0 {
            worst = worst.max(relative(ln_positive(x), x.ln()));
            x += 1.3e-5;
        }
        for x in [
            1.0 + f64::EPSILON,
            1.0 - f64::EPSILON / 2.0,
            std::f64::consts::SQRT_2,
            f64::MAX,
        ] {
            worst = worst.max(relative(ln_positive(x), x.ln()));
        }
        assert!(worst < 1e-15, "worst relative error {worst:e}");
        assert_eq!(ln_positive(1.0), 0.0);
        assert_eq!(ln_positive(2.0), std::f64::consts::LN_2);
    }
}
