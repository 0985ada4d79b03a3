//! Small numeric kernels the hot loops share.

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

#[cfg(test)]
mod tests {
    use super::sin_cos;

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
}
