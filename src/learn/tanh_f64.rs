//! `tanh` in f64 for the predictor's inference, as a loop the compiler vectorises.
//!
//! The MPC evaluates the predictor some forty times per control step (the policy's plan, the
//! warm start, the linearisation, the line search), 128 hidden units each, and libm's scalar
//! `tanh` (through `expm1`) took a tenth of a HalfCheetah T = 10 step. This one has no branch the
//! compiler cannot turn into a select: `tanh|x| = e / (e + 2)` with `e = expm1(2|x|)`, and
//! `expm1(y) = 2^k·p + (2^k − 1)` for `y = k·ln 2 + r`, `|r| ≤ ln 2 / 2`, `p = expm1(r)` by its
//! Taylor series to `r^14 / 14!` (the next term is below 2^−56 of `r`). `2^k − 1` is exact, so
//! the small `k` lose nothing to cancellation, and `k = 0` gives `e = p` exactly. The argument is
//! capped at 22, where `tanh` is 1 in f64. Against libm's `tanh` it differs by at most a few
//! units in the last place (the test holds it to 4), the same function to the predictor, whose
//! weights were fit in f32.

/// `ln 2` split so that `k · LN2_HI` is exact for the `k` reached here (`k ≤ 64`).
/// fdlibm's split: the high part has its last 21 mantissa bits zero.
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// `1.5 · 2^52`: adding it rounds to an integer held in the low bits of the mantissa.
const ROUND: f64 = 6_755_399_441_055_744.0;
/// Beyond this `tanh` rounds to 1 in f64.
const CAP: f64 = 22.0;
/// `1 / n!` for `n = 2 … 14`: `expm1(r) = r + r² Σ r^{n−2} / n!`.
const INV_FACTORIAL: [f64; 13] = [
    1.0 / 2.0,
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
    1.0 / 87_178_291_200.0,
];

/// `tanh(x)` to a few units in the last place; NaN stays NaN and the sign of zero is kept.
#[inline(always)]
pub fn tanh_f64(x: f64) -> f64 {
    let a = x.abs();
    // NaN fails the comparison and flows through.
    let y = 2.0 * if a > CAP { CAP } else { a };
    let shifted = y * std::f64::consts::LOG2_E + ROUND;
    let k = shifted - ROUND;
    let r = (y - k * LN2_HI) - k * LN2_LO;
    let mut c = INV_FACTORIAL[12];
    for f in INV_FACTORIAL[..12].iter().rev() {
        c = c * r + f;
    }
    let p = r + r * r * c;
    // 2^k from k's integer bits (k ≥ 0); a NaN's garbage exponent is multiplied by NaN.
    let k_bits = shifted.to_bits().wrapping_sub(ROUND.to_bits());
    let scale = f64::from_bits((k_bits.wrapping_add(1023) & 0x7ff) << 52);
    let e = scale * p + (scale - 1.0);
    (e / (e + 2.0)).copysign(x)
}

/// [`tanh_f64`] on every entry (four at a time where the CPU has AVX2: the same operations,
/// none fused, so the same bits).
pub fn tanh_in_place(xs: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        unsafe { tanh_avx2(xs) };
        return;
    }
    xs.iter_mut().for_each(|v| *v = tanh_f64(*v));
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn tanh_avx2(xs: &mut [f64]) {
    xs.iter_mut().for_each(|v| *v = tanh_f64(*v));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        let key = |v: f64| {
            let bits = v.to_bits() as i64;
            if bits < 0 { i64::MIN - bits } else { bits }
        };
        key(a).abs_diff(key(b))
    }

    #[test]
    fn it_is_libm_tanh_to_four_units_in_the_last_place() {
        let mut worst = (0u64, 0.0f64);
        let mut check = |x: f64| {
            let d = ulps(tanh_f64(x), x.tanh());
            if d > worst.0 {
                worst = (d, x);
            }
        };
        for i in -300_000..=300_000 {
            check(i as f64 * 1e-4); // [−30, 30]
        }
        for e in -320..3 {
            for m in [1.0, 1.7, 3.3, 7.9] {
                check(m * 10f64.powi(e));
                check(-m * 10f64.powi(e));
            }
        }
        assert!(worst.0 <= 4, "{} ulp at x = {}", worst.0, worst.1);
    }

    #[test]
    fn the_slice_is_the_scalar_function_bit_for_bit() {
        let xs: Vec<f64> = (-2000..2000).map(|i| i as f64 * 0.0137).collect();
        let mut ys = xs.clone();
        tanh_in_place(&mut ys);
        for (x, y) in xs.iter().zip(&ys) {
            assert_eq!(y.to_bits(), tanh_f64(*x).to_bits(), "x = {x}");
        }
    }

    #[test]
    fn the_special_values_are_tanh_s() {
        assert!(tanh_f64(f64::NAN).is_nan());
        assert_eq!(tanh_f64(f64::INFINITY), 1.0);
        assert_eq!(tanh_f64(f64::NEG_INFINITY), -1.0);
        assert_eq!(tanh_f64(0.0).to_bits(), 0.0f64.to_bits());
        assert_eq!(tanh_f64(-0.0).to_bits(), (-0.0f64).to_bits());
        assert_eq!(tanh_f64(25.0), 1.0);
        assert_eq!(tanh_f64(-1e-310), -1e-310);
    }
}
