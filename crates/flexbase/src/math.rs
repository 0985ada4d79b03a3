//! Small numeric kernels the hot loops share. With the default `fast-kernels` feature,
//! `sin_cos` and `atan2` are the short polynomial paths below (within 1 ulp of the
//! standard library, tested); without it they are the standard library's, and results
//! differ from the default build at the rounding level only.

/// `(sin x, cos x)` for an angle `x` (rad), within about one unit in the last place of
/// the standard library's for |x| ≤ 10⁵ rad and equal to it beyond (and for NaN or ±∞).
///
/// Forward kinematics needs a sine and a cosine per revolute joint at every call, and
/// glibc's `sincos` costs about 170 instructions, as much as the rest of that joint's
/// kinematics. Joint angles are small, so a short path suffices: reduce by the nearest
/// multiple k of π/2 (Cody–Waite, π/2 split into three parts whose leading two have 33
/// significant bits, so `k·part` is exact for |k| < 2²⁰), evaluate the Taylor series of
/// sin and cos on |r| ≤ π/4 to degrees 17 and 18 (truncation below 10⁻¹⁸), and rotate by
/// the quadrant k mod 4. About 40 instructions.
#[cfg(feature = "fast-kernels")]
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    // π/2 = PIO2_1 + PIO2_2 + PIO2_3 (+ 1e-37).
    const PIO2_1: f64 = 1.570_796_326_734_125_6; // 0x1.921fb544p+0
    const PIO2_2: f64 = 6.077_100_506_303_966e-11; // 0x1.0b4611a6p-34
    const PIO2_3: f64 = 2.022_266_248_795_950_6e-21; // 0x1.3198a2e037073p-69
    const TWO_OVER_PI: f64 = 0.636_619_772_367_581_3;
    // 1.5·2⁵²: adding and subtracting it rounds to the nearest integer (ties to even).
    const ROUND: f64 = 6_755_399_441_055_744.0;
    if x.is_nan() || x.abs() > 1.0e5 {
        return x.sin_cos();
    }
    let k = (x * TWO_OVER_PI + ROUND) - ROUND;
    let r = ((x - k * PIO2_1) - k * PIO2_2) - k * PIO2_3;
    let z = r * r;
    // Taylor coefficients (−1)ⁿ/(2n+1)! and (−1)ⁿ/(2n)!.
    const S: [f64; 8] = [
        -1.0 / 6.0,
        1.0 / 120.0,
        -1.0 / 5_040.0,
        1.0 / 362_880.0,
        -1.0 / 39_916_800.0,
        1.0 / 6_227_020_800.0,
        -1.0 / 1_307_674_368_000.0,
        1.0 / 355_687_428_096_000.0,
    ];
    const C: [f64; 8] = [
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40_320.0,
        -1.0 / 3_628_800.0,
        1.0 / 479_001_600.0,
        -1.0 / 87_178_291_200.0,
        1.0 / 20_922_789_888_000.0,
        -1.0 / 6_402_373_705_728_000.0,
    ];
    let ps = S[0]
        + z * (S[1] + z * (S[2] + z * (S[3] + z * (S[4] + z * (S[5] + z * (S[6] + z * S[7]))))));
    let pc = C[0]
        + z * (C[1] + z * (C[2] + z * (C[3] + z * (C[4] + z * (C[5] + z * (C[6] + z * C[7]))))));
    let s = r + r * z * ps;
    let c = (1.0 - 0.5 * z) + z * z * pc;
    match (k as i64) & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// `atan2(y, x)`: the angle (rad, in [−π, π]) of the point (x, y), within one unit in the
/// last place of the standard library's (measured); equal to it (the standard library is
/// called) when x or y is ±0, ±∞ or NaN, or |y/x| underflows to 0 or overflows.
///
/// φ = atan2(y, x) = sign(y)·(k·π/2 + s·atan(a)), a = min(|x|, |y|) / max(|x|, |y|) ∈ (0, 1],
/// k ∈ {0, 1, 2} and s = ±1 by the octant of (x, y).
///
/// The planar pose task takes an angle per evaluation, and glibc's `atan2` costs about 140
/// instructions; this one about 60. atan(a) = atan(c) + atan(t), t = (a − c)/(1 + a·c),
/// with c the midpoint of a's eighth of its binade for 2⁻⁶ ≤ a < 1 (so |t| ≤ a/16 and
/// |t| ≤ 1/32), c = 0 below (t = a, exactly) and c = 1 at a = 1; atan(t) = t + t³·P(t²)
/// with P the cubic of least maximum relative error on |t| ≤ 1/32 (Remez, 2⁻⁶²). atan(c)
/// and k·π/2 are each a leading part on the 2⁻⁴⁰ grid plus a trailing double, so the sum
/// of the leading parts is exact, and the error is that of the final addition (½ ulp), of
/// rounding a (½ ulp of a: up to 1 ulp of atan(a) where a lies just above a power of two
/// and atan(a) just below it) and of t (≤ 1.5 ulp of t, |t| ≤ atan(a)/12).
///
/// Largest error against the standard library over the 2.5 million points of the test
/// (every magnitude, subnormals, the octant edges, results near ±π): 1 ulp, at 4 % of the
/// points. Against the exact value (mpmath, 2·10⁵ random points, computed by a bit-exact
/// Python transcription): 1.41 ulp, where the standard library's is 0.52 ulp.
///
/// ```text
/// atan2(1, 1) = π/4,  atan2(1, −1) = 3π/4,  atan2(−0, −1) = −π,  atan2(1, 0) = π/2
/// ```
#[cfg(feature = "fast-kernels")]
#[inline]
pub(crate) fn atan2(y: f64, x: f64) -> f64 {
    let (ax, ay) = (x.abs(), y.abs());
    // One of the two quotients is a (the other 1/a), both rounded once; for (x, y) in one
    // register that is one division and one minimum.
    let (y_over_x, x_over_y) = (ay / ax, ax / ay);
    let a = if y_over_x < x_over_y { y_over_x } else { x_over_y };
    // Zeros, infinities, NaN and a ratio beyond the double range take the std path: a is
    // then 0 or NaN.
    if a.is_nan() || a <= 0.0 {
        return atan2_special(y, x);
    }
    // The row is a's biased exponent (1016…1023, a clamped to 2⁻⁷ for it) mod 8 and its
    // top three mantissa bits.
    let a_row = if a > 1.0 / 128.0 { a } else { 1.0 / 128.0 };
    let [c, atan_c_hi, atan_c_lo] = ATAN_ROWS[(a_row.to_bits() >> 49) as usize & 63];
    // a − c is exact (Sterbenz: c and a lie in the same binade or c = 0).
    let t = (a - c) / (1.0 + a * c);
    let z = t * t;
    let poly = ATAN_POLY[0] + z * (ATAN_POLY[1] + z * (ATAN_POLY[2] + z * ATAN_POLY[3]));
    let atan_t = t + t * z * poly;
    let [k_hi, k_lo, s] = OCTANTS[((x.to_bits() >> 63) << 1) as usize | (ax < ay) as usize];
    // Exact: both terms lie on the 2⁻⁴⁰ grid and the sum is below 4.
    let hi = k_hi + s * atan_c_hi;
    let lo = k_lo + s * (atan_c_lo + atan_t);
    (hi + lo).copysign(y)
}

#[cfg(feature = "fast-kernels")]
/// The standard library's `atan2`, out of line so that the fast path keeps its registers.
#[cold]
#[inline(never)]
fn atan2_special(y: f64, x: f64) -> f64 {
    y.atan2(x)
}

#[cfg(feature = "fast-kernels")]
/// P in atan(t) ≈ t + t³·P(t²): the cubic minimising max |(atan t − t − t³·P(t²))/t| over
/// |t| ≤ 1/32 (Remez exchange in mpmath at 200 bits; 1.8·10⁻¹⁹, and 2.0·10⁻¹⁹ with the
/// coefficients rounded to doubles). Taylor's −1/3, 1/5, −1/7, 1/9 would leave 8·10⁻¹⁷.
const ATAN_POLY: [f64; 4] = [
    -0.333_333_333_333_327_6,
    0.199_999_999_942_711_12,
    -0.142_856_965_645_035_22,
    0.110_895_026_600_313_39,
];

#[cfg(feature = "fast-kernels")]
/// [k·π/2 rounded to a multiple of 2⁻⁴⁰, the rest, s] for |atan2(y, x)| = k·π/2 + s·atan(a),
/// indexed by (x < 0)·2 + (|y| > |x|).
const OCTANTS: [[f64; 3]; 4] = [
    [0.0, 0.0, 1.0],
    [1.570_796_326_795_061_8, -1.651_399_537_242_659_1e-13, -1.0],
    [3.141_592_653_590_123_5, -3.302_799_074_485_318_3e-13, -1.0],
    [1.570_796_326_795_061_8, -1.651_399_537_242_659_1e-13, 1.0],
];

#[cfg(feature = "fast-kernels")]
/// [c, atan(c) rounded to a multiple of 2⁻⁴⁰, the rest] for the reduction in [`atan2`],
/// row 8·(e + 7) + j for a in the j-th eighth of [2ᵉ, 2ᵉ⁺¹): c = 0 for e = −7 (all a < 2⁻⁶),
/// c = 2ᵉ·(1 + (2j + 1)/16) (the eighth's midpoint) for e = −6…−1, c = 1 for e = 0 (a = 1;
/// rows 57…63 are never used). Generated with mpmath at 200 bits:
///
/// ```text
/// for e in range(-7, 1):
///     for j in range(8):
///         c = 0.0 if e == -7 else 1.0 if e == 0 else 2.0**e * (1 + (2*j + 1) / 16)
///         t = mpmath.atan(c); hi = mpmath.nint(t * 2**40) / 2**40
///         print(c, float(hi), float(t - hi))
/// ```
const ATAN_ROWS: [[f64; 3]; 64] = [
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0],
    [0.0166015625, 0.0166000375566, -3.687351696093925e-13],
    [0.0185546875, 0.018552558625742677, 1.4629977827345755e-13],
    [0.0205078125, 0.02050493823207944, 3.969281773373956e-13],
    [0.0224609375, 0.022457161509009893, -1.9322659668551035e-14],
    [0.0244140625, 0.02440921359539061, 1.8519759932018793e-13],
    [0.0263671875, 0.026361079640082608, 1.1818114419882867e-13],
    [0.0283203125, 0.028312744799222855, 1.1234502100051625e-13],
    [0.0302734375, 0.03026419423895277, -3.275243969029995e-13],
    [0.033203125, 0.03319093149730179, -1.9019602484525103e-13],
    [0.037109375, 0.037092354550622986, -2.311711909151965e-13],
    [0.041015625, 0.04099264824526472, -9.342738006162844e-16],
    [0.044921875, 0.04489169446242158, -7.508553918236113e-14],
    [0.048828125, 0.04878937530975236, -2.367382687258323e-13],
    [0.052734375, 0.052685573143207876, -7.783070425779749e-14],
    [0.056640625, 0.05658017058885889, 2.868224344130823e-13],
    [0.060546875, 0.06047305056381447, 2.928485113306103e-13],
    [0.06640625, 0.06630889491952985, 2.936396236331472e-13],
    [0.07421875, 0.07408292254876869, 2.6503812700193004e-13],
    [0.08203125, 0.08184798980346386, -3.8731344146697985e-13],
    [0.08984375, 0.08960317748460511, 2.666328563256556e-13],
    [0.09765625, 0.09734757348724088, -1.7205941815794483e-14],
    [0.10546875, 0.10508027341620618, 1.2334881435517348e-13],
    [0.11328125, 0.11280038120185054, -1.9115078202328874e-13],
    [0.12109375, 0.12050700969120953, 1.5029111666766794e-14],
    [0.1328125, 0.1320397616145783, 6.043887443683268e-14],
    [0.1484375, 0.14736148108841007, 2.415621841819661e-13],
    [0.1640625, 0.1626138285982961, -3.475197778126465e-13],
    [0.1796875, 0.17779022899230768, 3.683957255641417e-13],
    [0.1953125, 0.19288431225777458, 2.000825300228926e-13],
    [0.2109375, 0.20788992720190436, 3.5863712569020773e-13],
    [0.2265625, 0.22280115375906462, 3.298972729451928e-13],
    [0.2421875, 0.2376123138656112, -1.399607855153029e-13],
    [0.265625, 0.2596296294086642, -4.066554551652702e-13],
    [0.296875, 0.2885873618943151, -2.377130332718198e-13],
    [0.328125, 0.31705575320938806, -2.410483579353644e-13],
    [0.359375, 0.3450021772068794, 2.2568540210153875e-13],
    [0.390625, 0.37239844667692523, -1.7101024463200052e-13],
    [0.421875, 0.39922076957554964, -2.9707321540863573e-13],
    [0.453125, 0.42544963736963837, 4.0392245188937383e-13],
    [0.484375, 0.451069655988249, 2.744799390433405e-13],
    [0.53125, 0.48833395105612, 2.8553798869740095e-13],
    [0.59375, 0.5358112379608428, -3.7914522670517444e-13],
    [0.65625, 0.5807563535672671, 4.0332961020253744e-13],
    [0.71875, 0.623199329934323, -2.5710092846433486e-13],
    [0.78125, 0.6632029927059193, 1.7394118741011774e-13],
    [0.84375, 0.7008544078844352, 1.4968134570096255e-14],
    [0.90625, 0.736257428981844, -4.1585480564810063e-13],
    [0.96875, 0.7695264804060571, -3.9882916036441227e-13],
    [1.0, 0.7853981633970761, 3.7217737402433116e-13],
    [1.0, 0.7853981633970761, 3.7217737402433116e-13],
    [1.0, 0.7853981633970761, 3.7217737402433116e-13],
    [1.0, 0.7853981633970761, 3.7217737402433116e-13],
    [1.0, 0.7853981633970761, 3.7217737402433116e-13],
    [1.0, 0.7853981633970761, 3.7217737402433116e-13],
    [1.0, 0.7853981633970761, 3.7217737402433116e-13],
    [1.0, 0.7853981633970761, 3.7217737402433116e-13],
];

/// The symmetric matrix whose upper triangle is `a`'s (the inertias' authoritative half:
/// validated symmetric to 1e-9, their lower triangle is not read).
#[inline]
pub(crate) fn symmetric_from_upper(a: &nalgebra::Matrix3<f64>) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::new(
        a[(0, 0)],
        a[(0, 1)],
        a[(0, 2)],
        a[(0, 1)],
        a[(1, 1)],
        a[(1, 2)],
        a[(0, 2)],
        a[(1, 2)],
        a[(2, 2)],
    )
}

/// `(sin x, cos x)` from the standard library (the `fast-kernels` feature is off).
#[cfg(not(feature = "fast-kernels"))]
#[inline]
pub(crate) fn sin_cos(x: f64) -> (f64, f64) {
    x.sin_cos()
}

/// `atan2(y, x)` from the standard library (the `fast-kernels` feature is off).
#[cfg(not(feature = "fast-kernels"))]
#[inline]
pub(crate) fn atan2(y: f64, x: f64) -> f64 {
    y.atan2(x)
}

/// A deterministic xorshift sequence of uniform numbers in [−1, 1) for the crate's unit
/// tests (seeded; no dependency).
#[cfg(test)]
pub(crate) fn test_uniforms(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::{atan2, sin_cos};
    #[cfg(feature = "fast-kernels")]
    use super::{ATAN_ROWS, OCTANTS};

    /// Against the standard library over angles a joint sees, multiples of π/4 (the
    /// quadrant edges), tiny angles, and the fallbacks. Measured worst: 2.2e-16.
    #[test]
    fn sin_cos_matches_the_standard_library() {
        let mut state = 0x9E37_79B9_7F4A_7C15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut worst = 0.0_f64;
        let mut check = |x: f64| {
            let (s, c) = sin_cos(x);
            let (s0, c0) = x.sin_cos();
            let err = (s - s0).abs().max((c - c0).abs());
            worst = worst.max(err);
            // One ulp of 1 is 2.2e-16; the reduction adds |x|·1e-37.
            assert!(err <= 3.4e-16, "sin_cos({x:e}) = ({s:e}, {c:e}), std ({s0:e}, {c0:e})");
            // A sine as small as its angle keeps its relative accuracy.
            if x.abs() < 1e-3 && x != 0.0 {
                assert!(((s - s0) / s0).abs() <= 3.4e-16, "sin({x:e}) relative");
            }
        };
        for _ in 0..200_000 {
            check(20.0 * next() - 10.0);
            check(2.0e5 * next() - 1.0e5);
            check((next() - 0.5) * 1e-6);
        }
        for k in -40..=40 {
            let x = k as f64 * std::f64::consts::FRAC_PI_4;
            for d in [-1e-12, 0.0, 1e-12] {
                check(x + d);
            }
        }
        for x in [0.0, -0.0, 1e-300, 1.0e5, -1.0e5, 1.5e5, 1e300, f64::MIN_POSITIVE] {
            check(x);
        }
        assert!(sin_cos(f64::NAN).0.is_nan() && sin_cos(f64::INFINITY).1.is_nan());
        // The split of π/2 is the one documented (its parts as bit patterns).
        assert_eq!(1.570_796_326_734_125_6_f64.to_bits(), 0x3FF9_21FB_5440_0000);
        assert_eq!(6.077_100_506_303_966e-11_f64.to_bits(), 0x3DD0_B461_1A60_0000);
        assert_eq!(2.022_266_248_795_950_6e-21_f64.to_bits(), 0x3BA3_198A_2E03_7073);
        eprintln!("largest |Δ| against std: {worst:e}");
    }
    /// The tables of [`atan2`] are the documented values: c at the midpoint of its row's
    /// eighth of a binade, leading parts on the 2⁻⁴⁰ grid, and the sums accurate.
    #[test]
    #[cfg(feature = "fast-kernels")]
    fn atan2_tables_are_as_documented() {
        let on_grid = |v: f64| (v * 2f64.powi(40)).fract() == 0.0;
        for (row, &[c, hi, lo]) in ATAN_ROWS.iter().enumerate() {
            let (e, j) = (row as i32 / 8 - 7, row as i32 % 8);
            let expected = match e {
                -7 => 0.0,
                0 => 1.0,
                _ => 2f64.powi(e) * (1.0 + (2 * j + 1) as f64 / 16.0),
            };
            assert_eq!(c, expected, "row {row}");
            if (-6..0).contains(&e) {
                // A point of the row's eighth maps to this row.
                assert_eq!((c.to_bits() >> 49) as usize & 63, row);
            }
            assert!(on_grid(hi) && lo.abs() <= 2f64.powi(-41), "row {row}");
            assert!((hi + lo - c.atan()).abs() <= f64::EPSILON * c.atan(), "row {row}");
        }
        for (k, &[hi, lo, _]) in OCTANTS.iter().enumerate() {
            let k = [0.0, 1.0, 2.0, 1.0][k];
            assert!(on_grid(hi) && lo.abs() <= 2f64.powi(-41));
            assert_eq!(hi + lo, k * std::f64::consts::FRAC_PI_2);
        }
    }

    /// The distance in units in the last place between `r` and the standard library's
    /// `r0` (the number of doubles between them, both finite).
    fn ulps(r: f64, r0: f64) -> u64 {
        // Map the doubles onto the integers monotonically (−0 and +0 adjacent).
        let key = |v: f64| {
            let b = v.to_bits() as i64;
            if b < 0 {
                i64::MIN - b
            } else {
                b
            }
        };
        key(r).abs_diff(key(r0))
    }

    /// Against the standard library over random points of every magnitude and direction,
    /// the octant edges (y = ±x, x = 0, y = 0), results near ±π, subnormals and huge or
    /// tiny |y/x|, and the special values (bit for bit). Measured worst: 1 ulp.
    #[test]
    fn atan2_matches_the_standard_library() {
        let mut state = 0x2545_F491_4F6C_DD1D_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let mut worst = (0_u64, 0.0, 0.0);
        let (mut count, mut off_by_one) = (0_usize, 0_usize);
        let mut check = |y: f64, x: f64| {
            let (r, r0) = (atan2(y, x), y.atan2(x));
            count += 1;
            if r0.is_nan() {
                assert!(r.is_nan(), "atan2({y:e}, {x:e}) = {r:e}, std NaN");
                return;
            }
            assert_eq!(
                r.is_sign_negative(),
                r0.is_sign_negative(),
                "atan2({y:e}, {x:e}) = {r:e}, std {r0:e}: sign"
            );
            let d = ulps(r, r0);
            off_by_one += (d == 1) as usize;
            if d > worst.0 {
                worst = (d, y, x);
            }
            assert!(d <= 1, "atan2({y:e}, {x:e}) = {r:e}, std {r0:e}: {d} ulp");
            assert!(r.abs() <= std::f64::consts::PI, "atan2({y:e}, {x:e}) = {r:e}");
        };
        let unit = |bits: u64| (bits >> 11) as f64 / (1u64 << 53) as f64;
        let sign = |bits: u64| if bits & 1 == 0 { 1.0 } else { -1.0 };
        for _ in 0..300_000 {
            // Any finite doubles (random bits), both signs, all exponents and subnormals.
            let (u, v) = (next() & !(0x7FF << 52), next());
            let (ey, ex) = ((v % 2046) + 1, ((v >> 16) % 2046) + 1);
            check(
                f64::from_bits(u | (ey << 52)),
                f64::from_bits(next() & !(0x7FF << 52) | (ex << 52)),
            );
            // Nearby magnitudes (|y/x| within 2^±8): every row of the table.
            let e = (v >> 32) % 1800;
            let near = ((e + 100) as i64 + ((v >> 48) % 17) as i64 - 8) as u64;
            check(
                f64::from_bits(next() & !(0x7FF << 52) | ((e + 100) << 52)),
                f64::from_bits(next() & !(0x7FF << 52) | (near << 52)),
            );
            // Directions on a circle of random radius.
            let b = next();
            let angle = (2.0 * unit(b) - 1.0) * std::f64::consts::PI;
            let radius = 10f64.powf(40.0 * unit(next()) - 20.0);
            check(radius * angle.sin(), radius * angle.cos());
            // Subnormal and tiny against normal, and y ≈ ±x.
            let tiny = f64::from_bits(next() >> 12) * sign(b);
            let w = (2.0 * unit(next()) - 1.0) * 1e3;
            check(tiny, w);
            check(w, tiny);
            check(tiny, f64::from_bits(next() >> 12));
            let step = (1.0 + ((b >> 40) % 9) as f64 * f64::EPSILON) * sign(b >> 1);
            check(w * step, w);
            check(w, w * step);
        }
        // y = ±x exactly, and the smallest steps away from it, at many scales.
        for e in -1074..=1023 {
            let m = 2f64.powi(e);
            for (y, x) in [(m, m), (-m, m), (m, -m), (-m, -m)] {
                check(y, x);
                check(y, x * (1.0 + f64::EPSILON));
                check(y * (1.0 + f64::EPSILON), x);
            }
            // Results near ±π and ±π/2.
            for d in [f64::MIN_POSITIVE, 1e-300, 1e-20, 1e-8, 2f64.powi(-6)] {
                check(d * m, -m);
                check(-d * m, -m);
                check(m, d * m);
                check(-m, -d * m);
            }
        }
        // Special values, bit for bit (±0 keep their signs; atan2(±0, −0) = ±π).
        let specials = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            5e-324,
            -5e-324,
            1.0,
            -1.0,
            f64::MAX,
            -f64::MAX,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
        ];
        for y in specials {
            for x in specials {
                let (r, r0) = (atan2(y, x), y.atan2(x));
                if x.is_finite() && y.is_finite() && x != 0.0 && y != 0.0 {
                    check(y, x);
                } else {
                    assert!(
                        r.to_bits() == r0.to_bits() || r.is_nan() && r0.is_nan(),
                        "atan2({y:e}, {x:e}) = {r:e}, std {r0:e}"
                    );
                }
            }
        }
        assert_eq!(atan2(0.0, -0.0), std::f64::consts::PI);
        assert_eq!(atan2(-0.0, -0.0), -std::f64::consts::PI);
        assert_eq!(atan2(-0.0, 0.0).to_bits(), (-0.0_f64).to_bits());
        let (d, y, x) = worst;
        eprintln!(
            "{count} points, {off_by_one} off by 1 ulp; largest error against std: {d} ulp at \
             atan2({y:e}, {x:e})"
        );
    }
}
