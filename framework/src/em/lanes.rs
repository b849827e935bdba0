//! Four f64 lanes for the E-step kernel: an AVX2 + FMA version (x86_64, chosen at run time) and
//! a portable version that performs the same IEEE operations lane by lane, so that both give the
//! same bits and a result never depends on the CPU it was computed on.
//!
//! Auto-vectorisation does not help the E-step: its loops run over K options (8 or 20), too short
//! for the compiler's vector loops, which then fall back to scalar code. Writing the kernel once
//! over [`Lanes`] puts exactly one vector operation where the recursion has one. No crate offers
//! run-time dispatched f64×4 arithmetic on stable Rust with this bit-for-bit guarantee between
//! the vector and the portable code, hence this small module.
#![allow(unsafe_code)]

/// Four f64 lanes and the operations the E-step needs. Every method is lane-wise IEEE arithmetic
/// (one rounding per operation, `mul_add` one rounding in all), so implementations agree bit for
/// bit.
pub trait Lanes: Copy {
    /// Every lane `v`.
    fn splat(v: f64) -> Self;
    /// Lane-wise `+`.
    fn add(self, o: Self) -> Self;
    /// Lane-wise `−`.
    fn sub(self, o: Self) -> Self;
    /// Lane-wise `×`.
    fn mul(self, o: Self) -> Self;
    /// `self × a + b`, rounded once (fused multiply–add).
    fn mul_add(self, a: Self, b: Self) -> Self;
    /// `if self > o { self } else { o }` per lane (inputs are never NaN here).
    fn max(self, o: Self) -> Self;
    /// `if self < o { self } else { o }` per lane.
    fn min(self, o: Self) -> Self;
    /// The lanes of `self` where `m > 0`, +0 elsewhere.
    fn where_positive(self, m: Self) -> Self;
    /// The lanes of `self` where `m > 0`, those of `other` elsewhere.
    fn where_positive_or(self, m: Self, other: Self) -> Self;
    /// 2^j for lanes holding integers j in [−1022, 1023], from the exponent bits.
    fn pow2(self) -> Self;

    /// Lanes from four values.
    fn load(s: &[f64; 4]) -> Self;
    /// Writes the lanes.
    fn store(self, s: &mut [f64; 4]);
    /// Lanes from the first min(len, 4) values of `s`, `fill` in the others.
    fn load_partial(s: &[f64], fill: f64) -> Self;
    /// Writes the first min(len, 4) lanes into `s`.
    fn store_partial(self, s: &mut [f64]);
    /// Lane-wise `÷`.
    fn div(self, o: Self) -> Self;
    /// 2^−e in every lane holding a positive finite x with binary exponent e (so that
    /// x · 2^−e ∈ [1, 2)); 2^1023 for subnormal x (then x · 2^1023 ∈ [2^−51, 2)). Read from the
    /// exponent bits, exact, no division.
    fn exponent_scale(self) -> Self;
    /// (l₀ + l₂) + (l₁ + l₃) in every lane: the fixed order of every horizontal sum (`+` is
    /// commutative in IEEE arithmetic, so every lane holds the same bits).
    fn sum_all(self) -> Self;
    /// max(max(l₀, l₂), max(l₁, l₃)) in every lane (lanes may differ only in the sign of a zero:
    /// the pairs are compared in the order of [`Avx2`]'s shuffles).
    fn max_all(self) -> Self;
    /// Lane 0.
    fn first(self) -> f64;
    /// The 4 × 4 transpose: lane j of vector i of the result is lane i of `rows[j]` (moves
    /// data only, no rounding).
    fn transpose(rows: [Self; 4]) -> [Self; 4];
    /// Bit j set where lane j of `self` is greater than that of `o` (false for NaN).
    fn mask_gt(self, o: Self) -> u32;
    /// The binary exponent field of each lane minus the bias, ((bits >> 52) & 0x7ff) − 1023, as
    /// an f64 (exact): e for a normal x ∈ [2^e, 2^(e+1)), −1023 for 0 and subnormal x.
    fn exponent(self) -> Self;
}

/// The bits of 2^52: OR-ing an integer below 2^52 into its mantissa gives 2^52 + that integer.
const TWO_52_BITS: u64 = 0x4330_0000_0000_0000;
/// 2^52.
const TWO_52: f64 = 4_503_599_627_370_496.0;

/// The exponent bits of an f64.
const EXPONENT_BITS: u64 = 0x7ff << 52;
/// The bits of 2^1023 plus those of 2^0: subtracting x's exponent bits gives 2^−e.
const SCALE_BITS: u64 = 2046 << 52;

/// The portable lanes: plain arrays, the same operations as [`Avx2`].
#[derive(Debug, Clone, Copy)]
pub struct Portable([f64; 4]);

/// 1.5 · 2^52: adding and subtracting it rounds to the nearest integer.
const ROUND: f64 = 6_755_399_441_055_744.0;

#[inline(always)]
fn larger(x: f64, y: f64) -> f64 {
    if x > y { x } else { y }
}

#[inline(always)]
fn smaller(x: f64, y: f64) -> f64 {
    if x < y { x } else { y }
}

#[inline(always)]
fn zip4(a: [f64; 4], b: [f64; 4], f: impl Fn(f64, f64) -> f64) -> Portable {
    Portable([f(a[0], b[0]), f(a[1], b[1]), f(a[2], b[2]), f(a[3], b[3])])
}

impl Lanes for Portable {
    #[inline(always)]
    fn splat(v: f64) -> Self {
        Portable([v; 4])
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        zip4(self.0, o.0, |x, y| x + y)
    }
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        zip4(self.0, o.0, |x, y| x - y)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        zip4(self.0, o.0, |x, y| x * y)
    }
    #[inline(always)]
    fn mul_add(self, a: Self, b: Self) -> Self {
        let (x, a, b) = (self.0, a.0, b.0);
        Portable(std::array::from_fn(|i| x[i].mul_add(a[i], b[i])))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        zip4(self.0, o.0, larger)
    }
    #[inline(always)]
    fn min(self, o: Self) -> Self {
        zip4(self.0, o.0, smaller)
    }
    #[inline(always)]
    fn where_positive(self, m: Self) -> Self {
        zip4(self.0, m.0, |x, m| if m > 0.0 { x } else { 0.0 })
    }
    #[inline(always)]
    fn where_positive_or(self, m: Self, other: Self) -> Self {
        let (x, m, y) = (self.0, m.0, other.0);
        Portable(std::array::from_fn(
            |i| if m[i] > 0.0 { x[i] } else { y[i] },
        ))
    }
    #[inline(always)]
    fn pow2(self) -> Self {
        let p = |j: f64| f64::from_bits((j + (1023.0 + ROUND)).to_bits() << 52);
        Portable(self.0.map(p))
    }

    #[inline(always)]
    fn load(s: &[f64; 4]) -> Self {
        Portable(*s)
    }
    #[inline(always)]
    fn store(self, s: &mut [f64; 4]) {
        *s = self.0;
    }
    #[inline(always)]
    fn load_partial(s: &[f64], fill: f64) -> Self {
        let mut v = [fill; 4];
        for (v, x) in v.iter_mut().zip(s) {
            *v = *x;
        }
        Portable(v)
    }
    #[inline(always)]
    fn store_partial(self, s: &mut [f64]) {
        for (x, v) in s.iter_mut().zip(self.0) {
            *x = v;
        }
    }
    #[inline(always)]
    fn div(self, o: Self) -> Self {
        zip4(self.0, o.0, |x, y| x / y)
    }
    #[inline(always)]
    fn exponent_scale(self) -> Self {
        Portable(
            self.0
                .map(|x| f64::from_bits(SCALE_BITS - (x.to_bits() & EXPONENT_BITS))),
        )
    }
    #[inline(always)]
    fn sum_all(self) -> Self {
        let a = self.0;
        Portable::splat((a[0] + a[2]) + (a[1] + a[3]))
    }
    #[inline(always)]
    fn max_all(self) -> Self {
        let a = self.0;
        let h = [
            larger(a[0], a[2]),
            larger(a[1], a[3]),
            larger(a[2], a[0]),
            larger(a[3], a[1]),
        ];
        Portable([
            larger(h[0], h[1]),
            larger(h[1], h[0]),
            larger(h[2], h[3]),
            larger(h[3], h[2]),
        ])
    }
    #[inline(always)]
    fn first(self) -> f64 {
        self.0[0]
    }
    #[inline(always)]
    fn transpose(rows: [Self; 4]) -> [Self; 4] {
        std::array::from_fn(|i| Portable(std::array::from_fn(|j| rows[j].0[i])))
    }
    #[inline(always)]
    fn mask_gt(self, o: Self) -> u32 {
        (0..4).fold(0, |m, j| m | (u32::from(self.0[j] > o.0[j]) << j))
    }
    #[inline(always)]
    fn exponent(self) -> Self {
        Portable(
            self.0.map(|x| {
                f64::from_bits(((x.to_bits() >> 52) & 0x7ff) | TWO_52_BITS) - TWO_52 - 1023.0
            }),
        )
    }
}

#[cfg(target_arch = "x86_64")]
pub use avx2::Avx2;

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{EXPONENT_BITS, Lanes, ROUND, SCALE_BITS, TWO_52, TWO_52_BITS};
    use std::arch::x86_64::*;

    /// Lane masks selecting the first 0, 1, 2, 3 or 4 lanes.
    const MASKS: [[i64; 4]; 5] = [
        [0, 0, 0, 0],
        [-1, 0, 0, 0],
        [-1, -1, 0, 0],
        [-1, -1, -1, 0],
        [-1, -1, -1, -1],
    ];

    /// The mask of the first min(len, 4) lanes.
    #[inline(always)]
    fn mask(len: usize) -> __m256i {
        // SAFETY: reads one `[i64; 4]` of a constant table (AVX, see the impl below).
        unsafe { _mm256_loadu_si256(MASKS[len.min(4)].as_ptr().cast()) }
    }

    /// AVX2 + FMA lanes. Only used inside functions compiled with
    /// `#[target_feature(enable = "avx2,fma")]` and called after run-time detection of both;
    /// the module is crate-private so that no safe code outside this crate can run these
    /// instructions on a CPU without them.
    #[derive(Debug, Clone, Copy)]
    pub struct Avx2(__m256d);

    // SAFETY (every method): the intrinsics need AVX2 and FMA, which the caller established by
    // run-time detection before entering the `target_feature` function these are inlined into;
    // loads and stores go through `&[f64; 4]`, so they are in bounds.
    impl Lanes for Avx2 {
        #[inline(always)]
        fn splat(v: f64) -> Self {
            unsafe { Avx2(_mm256_set1_pd(v)) }
        }
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            unsafe { Avx2(_mm256_add_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            unsafe { Avx2(_mm256_sub_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            unsafe { Avx2(_mm256_mul_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn mul_add(self, a: Self, b: Self) -> Self {
            unsafe { Avx2(_mm256_fmadd_pd(self.0, a.0, b.0)) }
        }
        // maxpd(a, b) = a > b ? a : b.
        #[inline(always)]
        fn max(self, o: Self) -> Self {
            unsafe { Avx2(_mm256_max_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn min(self, o: Self) -> Self {
            unsafe { Avx2(_mm256_min_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn where_positive(self, m: Self) -> Self {
            unsafe {
                let positive = _mm256_cmp_pd::<_CMP_GT_OQ>(m.0, _mm256_setzero_pd());
                Avx2(_mm256_and_pd(positive, self.0))
            }
        }
        #[inline(always)]
        fn where_positive_or(self, m: Self, other: Self) -> Self {
            unsafe {
                let positive = _mm256_cmp_pd::<_CMP_GT_OQ>(m.0, _mm256_setzero_pd());
                Avx2(_mm256_blendv_pd(other.0, self.0, positive))
            }
        }
        #[inline(always)]
        fn pow2(self) -> Self {
            unsafe {
                let v = _mm256_add_pd(self.0, _mm256_set1_pd(1023.0 + ROUND));
                Avx2(_mm256_castsi256_pd(_mm256_slli_epi64::<52>(
                    _mm256_castpd_si256(v),
                )))
            }
        }

        #[inline(always)]
        fn load(s: &[f64; 4]) -> Self {
            unsafe { Avx2(_mm256_loadu_pd(s.as_ptr())) }
        }
        #[inline(always)]
        fn store(self, s: &mut [f64; 4]) {
            unsafe { _mm256_storeu_pd(s.as_mut_ptr(), self.0) }
        }
        // Masked loads and stores touch only the lanes whose mask is set: the first
        // min(len, 4) elements of the slice.
        #[inline(always)]
        fn load_partial(s: &[f64], fill: f64) -> Self {
            unsafe {
                let mask = mask(s.len());
                let v = _mm256_maskload_pd(s.as_ptr(), mask);
                Avx2(_mm256_blendv_pd(
                    _mm256_set1_pd(fill),
                    v,
                    _mm256_castsi256_pd(mask),
                ))
            }
        }
        // Plain stores of one, two or three lanes: AMD's masked stores (vmaskmovpd) are
        // microcoded and cost tens of cycles.
        #[inline(always)]
        fn store_partial(self, s: &mut [f64]) {
            unsafe {
                let lo = _mm256_castpd256_pd128(self.0);
                let p = s.as_mut_ptr();
                match s.len() {
                    0 => {}
                    1 => _mm_store_sd(p, lo),
                    2 => _mm_storeu_pd(p, lo),
                    3 => {
                        _mm_storeu_pd(p, lo);
                        _mm_store_sd(p.add(2), _mm256_extractf128_pd::<1>(self.0));
                    }
                    _ => _mm256_storeu_pd(p, self.0),
                }
            }
        }
        #[inline(always)]
        fn div(self, o: Self) -> Self {
            unsafe { Avx2(_mm256_div_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn exponent_scale(self) -> Self {
            unsafe {
                let bits = _mm256_and_si256(
                    _mm256_castpd_si256(self.0),
                    _mm256_set1_epi64x(EXPONENT_BITS as i64),
                );
                Avx2(_mm256_castsi256_pd(_mm256_sub_epi64(
                    _mm256_set1_epi64x(SCALE_BITS as i64),
                    bits,
                )))
            }
        }
        // (l0, l1, l2, l3) + (l2, l3, l0, l1), then + the neighbour within each half: every
        // lane is (l0 + l2) + (l1 + l3) or, the same bits, (l1 + l3) + (l0 + l2).
        #[inline(always)]
        fn sum_all(self) -> Self {
            unsafe {
                let h = _mm256_add_pd(self.0, _mm256_permute2f128_pd::<1>(self.0, self.0));
                Avx2(_mm256_add_pd(h, _mm256_permute_pd::<0b0101>(h)))
            }
        }
        #[inline(always)]
        fn max_all(self) -> Self {
            unsafe {
                let h = _mm256_max_pd(self.0, _mm256_permute2f128_pd::<1>(self.0, self.0));
                Avx2(_mm256_max_pd(h, _mm256_permute_pd::<0b0101>(h)))
            }
        }
        #[inline(always)]
        fn first(self) -> f64 {
            unsafe { _mm256_cvtsd_f64(self.0) }
        }
        #[inline(always)]
        fn transpose([r0, r1, r2, r3]: [Self; 4]) -> [Self; 4] {
            unsafe {
                let t0 = _mm256_unpacklo_pd(r0.0, r1.0);
                let t1 = _mm256_unpackhi_pd(r0.0, r1.0);
                let t2 = _mm256_unpacklo_pd(r2.0, r3.0);
                let t3 = _mm256_unpackhi_pd(r2.0, r3.0);
                [
                    Avx2(_mm256_permute2f128_pd::<0x20>(t0, t2)),
                    Avx2(_mm256_permute2f128_pd::<0x20>(t1, t3)),
                    Avx2(_mm256_permute2f128_pd::<0x31>(t0, t2)),
                    Avx2(_mm256_permute2f128_pd::<0x31>(t1, t3)),
                ]
            }
        }
        #[inline(always)]
        fn mask_gt(self, o: Self) -> u32 {
            unsafe { _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(self.0, o.0)) as u32 }
        }
        #[inline(always)]
        fn exponent(self) -> Self {
            unsafe {
                let field = _mm256_and_si256(
                    _mm256_srli_epi64::<52>(_mm256_castpd_si256(self.0)),
                    _mm256_set1_epi64x(0x7ff),
                );
                let biased = _mm256_castsi256_pd(_mm256_or_si256(
                    field,
                    _mm256_set1_epi64x(TWO_52_BITS as i64),
                ));
                Avx2(_mm256_sub_pd(
                    _mm256_sub_pd(biased, _mm256_set1_pd(TWO_52)),
                    _mm256_set1_pd(1023.0),
                ))
            }
        }
    }
}

const LOG2E: f64 = std::f64::consts::LOG2_E;
// ln 2 split so that k · LN2_HI is exact for |k| < 2^11 (Cody–Waite).
const LN2_HI: f64 = 0.693_147_180_369_123_8;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
/// 1/i!, i = 0..=13.
const INV_FACTORIAL: [f64; 14] = [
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

/// exp(x) for x ≤ 0 on every lane (x > 0 gives 1; NaN must not be passed), with fused
/// multiply–adds: x = k ln 2 + r with |r| ≤ ln 2 / 2 (Cody–Waite range reduction), the degree-13
/// Taylor polynomial of exp(r) by Estrin's scheme (dependency depth 4 instead of Horner's 13,
/// which made the E-step wait on its exponentials) and 2^k from the exponent bits. Relative error < 5e-16 over (−708, 0] (tested against `f64::exp`). From −708 down
/// the result is 0 instead of a subnormal number: a likelihood e^−708 times smaller than the
/// step's most likely option's changes no posterior, while subnormal arithmetic runs one to two
/// orders of magnitude slower on x86 (every impossible action, log-likelihood −∞, would pay it).
#[inline(always)]
pub fn exp_neg<L: Lanes>(x: L) -> L {
    let s = L::splat;
    let c = |i: usize| s(INV_FACTORIAL[i]);
    let keep = x.add(s(708.0));
    let x = x.max(s(-708.0)).min(s(0.0));
    // k ∈ [−1022, 0]: 2^k is a normal number.
    let k = x.mul(s(LOG2E)).add(s(ROUND)).sub(s(ROUND));
    let minus_k = s(0.0).sub(k);
    let r = minus_k.mul_add(s(LN2_HI), x);
    let r = minus_k.mul_add(s(LN2_LO), r);
    let r2 = r.mul(r);
    let r4 = r2.mul(r2);
    let r8 = r4.mul(r4);
    let q0 = c(1).mul_add(r, c(0));
    let q1 = c(3).mul_add(r, c(2));
    let q2 = c(5).mul_add(r, c(4));
    let q3 = c(7).mul_add(r, c(6));
    let q4 = c(9).mul_add(r, c(8));
    let q5 = c(11).mul_add(r, c(10));
    let q6 = c(13).mul_add(r, c(12));
    let u0 = q1.mul_add(r2, q0);
    let u1 = q3.mul_add(r2, q2);
    let u2 = q5.mul_add(r2, q4);
    let v0 = u1.mul_add(r4, u0);
    let v1 = q6.mul_add(r4, u2);
    let p = v1.mul_add(r8, v0);
    p.mul(k.pow2()).where_positive(keep)
}

/// Whether this CPU runs the [`Avx2`] lanes.
#[cfg(target_arch = "x86_64")]
pub fn has_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// Whether this CPU runs the AVX2 lanes (never on other architectures).
#[cfg(not(target_arch = "x86_64"))]
pub fn has_avx2() -> bool {
    false
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    fn exp1(x: f64) -> f64 {
        let mut a = [0.0; 4];
        exp_neg(Portable::splat(x)).store(&mut a);
        a[0]
    }

    #[test]
    fn exp_matches_the_library_exp() {
        let mut worst: f64 = 0.0;
        let mut x = -707.999;
        while x <= 0.0 {
            let (a, b) = (exp1(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
            x += 0.00137;
        }
        assert!(worst < 5e-16, "worst relative error {worst:e}");
        for x in [-708.0, -708.5, -709.0, -720.0, -745.0, -746.0, -1e300] {
            assert_eq!(exp1(x), 0.0, "{x}");
        }
        assert_eq!(exp1(f64::NEG_INFINITY), 0.0);
        assert_eq!(exp1(0.0), 1.0);
        assert_eq!(exp1(3.0), 1.0);
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_lanes_equal_portable_lanes_bit_for_bit() {
        if !has_avx2() {
            return;
        }
        #[target_feature(enable = "avx2,fma")]
        fn run(a: [f64; 4], b: [f64; 4], c: [f64; 4]) -> Vec<u64> {
            fn all<L: Lanes>(a: [f64; 4], b: [f64; 4], c: [f64; 4]) -> Vec<u64> {
                let (x, y, z) = (L::load(&a), L::load(&b), L::load(&c));
                let mut out = Vec::new();
                for v in [
                    x.add(y),
                    x.sub(y),
                    x.mul(y),
                    x.div(y),
                    x.mul_add(y, z),
                    x.max(y),
                    x.min(y),
                    y.where_positive(x),
                    y.where_positive_or(x, z),
                    exp_neg(x.sub(y.mul(y))),
                    L::splat(-17.0).pow2(),
                    x.mul(x).exponent_scale(),
                    x.sum_all(),
                    x.max_all(),
                    x.exponent(),
                    x.mul(x).mul(x).mul(x).exponent(),
                    L::transpose([x, y, z, x.add(y)])[0],
                    L::transpose([x, y, z, x.add(y)])[1],
                    L::transpose([x, y, z, x.add(y)])[2],
                    L::transpose([x, y, z, x.add(y)])[3],
                    L::splat(f64::from(x.mask_gt(y))),
                ] {
                    let mut o = [0.0; 4];
                    v.store(&mut o);
                    out.extend(o.map(f64::to_bits));
                }
                out.push(z.first().to_bits());
                out
            }
            let portable = all::<Portable>(a, b, c);
            assert_eq!(all::<Avx2>(a, b, c), portable);
            portable
        }
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 60.0 - 30.0
        };
        for _ in 0..2000 {
            let (a, b, c) = (
                std::array::from_fn(|_| next()),
                std::array::from_fn(|_| next()),
                std::array::from_fn(|_| next()),
            );
            // SAFETY: the CPU has AVX2 and FMA.
            unsafe { run(a, b, c) };
        }
    }
}
