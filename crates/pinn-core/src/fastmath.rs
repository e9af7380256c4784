//! A branch-free `exp` that vectorises (the C library's `exp` is a call per element, and after
//! AVX-512 products it pays the AVX-SSE transition penalty: see shared/refs/speed-notes.md).
//!
//! `exp(x) = 2^k e^r` with `k = round(x / ln 2)` by the magic-number trick (no float-to-int
//! conversion), `r = x - k ln 2` in two parts (Cody-Waite), `e^r` by its Taylor polynomial on
//! `|r| <= ln 2 / 2` (degree 7 in f32, 12 in f64: truncation below one ulp), and `2^k` built from
//! the exponent bits. Inputs are clamped to the finite range, so the result is never NaN for a
//! finite input; it is accurate to a few ulps (tested against `f64::exp`).

/// The fast `exp` of a floating-point type.
pub trait FastExp: Copy {
    /// `e^x`, accurate to a few ulps for finite `x`, `0` below the smallest normal and `+inf`
    /// never (clamped to the largest finite power of two times e^r).
    fn exp_fast(self) -> Self;
}

impl FastExp for f32 {
    #[inline(always)]
    fn exp_fast(self) -> f32 {
        const MAGIC: f32 = 12_582_912.0; // 1.5 * 2^23
        let x = self.clamp(-87.0, 88.0);
        let y = x * std::f32::consts::LOG2_E + MAGIC;
        let k = y - MAGIC;
        let r = (x - k * 0.693_145_75) - k * 1.428_606_8e-6;
        let mut p = 1.0 / 5040.0;
        for c in [1.0 / 720.0, 1.0 / 120.0, 1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0, 1.0] {
            p = p * r + c;
        }
        let bits = (y.to_bits().wrapping_sub(MAGIC.to_bits()).wrapping_add(127)) << 23;
        p * f32::from_bits(bits)
    }
}

impl FastExp for f64 {
    #[inline(always)]
    fn exp_fast(self) -> f64 {
        const MAGIC: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52
        let x = self.clamp(-708.0, 709.0);
        let y = x * std::f64::consts::LOG2_E + MAGIC;
        let k = y - MAGIC;
        let r = (x - k * 0.693_147_180_369_123_8) - k * 1.908_214_929_270_587_7e-10;
        let mut p = 1.0 / 479_001_600.0;
        for c in [
            1.0 / 39_916_800.0,
            1.0 / 3_628_800.0,
            1.0 / 362_880.0,
            1.0 / 40_320.0,
            1.0 / 5040.0,
            1.0 / 720.0,
            1.0 / 120.0,
            1.0 / 24.0,
            1.0 / 6.0,
            0.5,
            1.0,
            1.0,
        ] {
            p = p * r + c;
        }
        let bits = (y.to_bits().wrapping_sub(MAGIC.to_bits()).wrapping_add(1023)) << 52;
        p * f64::from_bits(bits)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_library_exp() {
        let mut worst = (0.0f64, 0.0f64);
        for i in -20_000..=20_000 {
            let x = i as f64 * 0.0351; // up to +-702
            worst.0 = worst.0.max((x.exp_fast() - x.exp()).abs() / x.exp());
            let x32 = (x / 8.1) as f32; // up to +-87
            let want = (x32 as f64).exp();
            worst.1 = worst.1.max((x32.exp_fast() as f64 - want).abs() / want);
        }
        assert!(worst.0 < 4.0 * f64::EPSILON, "f64 {:e}", worst.0);
        assert!(worst.1 < 4.0 * f32::EPSILON as f64, "f32 {:e}", worst.1);
        assert_eq!(0.0f64.exp_fast(), 1.0);
        assert!((-1000.0f64).exp_fast() < 1e-300 && 1000.0f64.exp_fast().is_finite());
    }
}
