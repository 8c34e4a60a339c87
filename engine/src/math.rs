//! Branch-free, vectorisable elementary functions for the world step.
//!
//! The standard library's `sin`/`cos` are libm calls that keep a loop scalar; these are plain
//! f32 arithmetic (Cody-Waite range reduction, minimax-style polynomials) that LLVM
//! vectorises on baseline x86-64. They are deterministic: no fused multiply-adds are emitted
//! (Rust never contracts `a * b + c`), so results are bitwise identical on every CPU.

use std::f32::consts::{FRAC_2_PI, PI, TAU};

pub(crate) mod simd;

use simd::F8;

/// 1.5 * 2^23: adding and subtracting it rounds an f32 of magnitude < 2^22 to the nearest
/// integer (ties to even) with plain arithmetic, which vectorises where `round()` does not.
const ROUND_MAGIC: f32 = 12_582_912.0;

/// Nearest integer, ties to even, for |x| < 2^22.
#[inline(always)]
pub fn round_nearest(x: f32) -> f32 {
    (x + ROUND_MAGIC) - ROUND_MAGIC
}

/// The low bits of `q = round_nearest(y)` as an integer, read from `y + ROUND_MAGIC`: that
/// sum lies in [2^23, 2^24) for |y| < 2^22, where its mantissa is exactly `q + 2^22`, and
/// 2^22 is a multiple of 4, so its bits agree with `q as i32` in the two low bits the
/// quadrant needs (and in `+ 1` of them). An integer bit cast vectorises; a float-to-int
/// conversion (`as i32`, with Rust's saturation and NaN rules) does not.
#[inline(always)]
fn quadrant_bits(shifted: f32) -> i32 {
    shifted.to_bits() as i32
}

/// (sin x, cos x), absolute error below 4e-7 for |x| <= 1e3.
#[inline(always)]
pub fn sin_cos(x: f32) -> (f32, f32) {
    // Reduce to r in [-pi/4, pi/4] with x = q * pi/2 + r. Cody-Waite: pi/2 split in three
    // parts (Cephes' constants) whose first has few mantissa bits, so q * part is exact.
    let shifted = x * FRAC_2_PI + ROUND_MAGIC;
    let q = shifted - ROUND_MAGIC; // `round_nearest(x * FRAC_2_PI)`
    let r = ((x - q * 1.570_312_5) - q * 4.837_513e-4) - q * 7.549_79e-8;
    let r2 = r * r;
    // Taylor-derived polynomials truncated where the remainder is below f32 epsilon on
    // [-pi/4, pi/4].
    let s = r + r * r2 * (-1.666_666_6e-1 + r2 * (8.333_331e-3 + r2 * (-1.984_087e-4 + r2 * 2.752_6e-6)));
    let c = 1.0 + r2 * (-0.5 + r2 * (4.166_664_6e-2 + r2 * (-1.388_731_6e-3 + r2 * 2.443_315_7e-5)));
    let qi = quadrant_bits(shifted);
    let swap = qi & 1 != 0;
    let (sv, cv) = if swap { (c, s) } else { (s, c) };
    // Quadrants 1 and 2 negate sin; quadrants 2 and 3 negate cos.
    let sin_neg = qi & 2 != 0;
    let cos_neg = (qi.wrapping_add(1)) & 2 != 0;
    (if sin_neg { -sv } else { sv }, if cos_neg { -cv } else { cv })
}

/// tan x for |x| < pi/2 (the steering angle), as sin/cos.
#[inline(always)]
pub fn tan(x: f32) -> f32 {
    let (s, c) = sin_cos(x);
    s / c
}

/// Wraps an angle to [-pi, pi].
#[inline(always)]
pub fn wrap_angle(x: f32) -> f32 {
    x - TAU * round_nearest(x * (1.0 / TAU))
}

/// `x` clamped to [lo, hi] with plain compare-and-select, which compiles to one min and one
/// max instruction (`f32::clamp`'s NaN rules cost extra instructions per call). A NaN stays
/// NaN: callers sanitise external inputs first.
#[inline(always)]
pub fn clamp(x: f32, lo: f32, hi: f32) -> f32 {
    let x = if x < lo { lo } else { x };
    if x > hi { hi } else { x }
}

/// Distance response of the features: sign(d) max(0, 1 - |d| / h).
#[inline(always)]
pub fn horizon_response(d: f32, inv_h: f32) -> f32 {
    let m = (1.0 - d.abs() * inv_h).max(0.0);
    if d < 0.0 {
        -m
    } else if d > 0.0 {
        m
    } else {
        1.0
    }
}

/// `sin_cos` on eight lanes: the same operations in the same order, so every lane is
/// bitwise equal to the scalar function's result (tested below).
#[inline(always)]
pub fn sin_cos8(x: F8) -> (F8, F8) {
    let shifted = x * FRAC_2_PI + ROUND_MAGIC;
    let q = shifted - ROUND_MAGIC;
    let r = ((x - q * 1.570_312_5) - q * 4.837_513e-4) - q * 7.549_79e-8;
    let r2 = r * r;
    let s = r + r * r2 * (-1.666_666_6e-1 + r2 * (8.333_331e-3 + r2 * (-1.984_087e-4 + r2 * 2.752_6e-6)));
    let c = 1.0 + r2 * (-0.5 + r2 * (4.166_664_6e-2 + r2 * (-1.388_731_6e-3 + r2 * 2.443_315_7e-5)));
    let qi = shifted.bits_i32(); // `quadrant_bits`
    let swap = qi.and(1).nonzero();
    let (sv, cv) = (swap.select(c, s), swap.select(s, c));
    let sin_neg = qi.and(2).nonzero();
    let cos_neg = qi.plus(1).and(2).nonzero();
    (sin_neg.select(-sv, sv), cos_neg.select(-cv, cv))
}

#[inline(always)]
pub fn round_nearest8(x: F8) -> F8 {
    (x + ROUND_MAGIC) - ROUND_MAGIC
}

/// `tan` on eight lanes.
#[inline(always)]
pub fn tan8(x: F8) -> F8 {
    let (s, c) = sin_cos8(x);
    s / c
}

/// `wrap_angle` on eight lanes.
#[inline(always)]
pub fn wrap_angle8(x: F8) -> F8 {
    x - TAU * round_nearest8(x * (1.0 / TAU))
}

/// `clamp` on eight lanes (the same compare-and-select).
#[inline(always)]
pub fn clamp8(x: F8, lo: f32, hi: f32) -> F8 {
    let (lo, hi) = (F8::splat(lo), F8::splat(hi));
    let x = x.lt(lo).select(lo, x);
    x.gt(hi).select(hi, x)
}

/// Half-turn constant re-exported for callers that wrap headings.
pub const HALF_TURN: f32 = PI;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sin_cos_matches_libm() {
        let mut worst = 0.0f64;
        let mut x = -50.0f32;
        while x < 50.0 {
            let (s, c) = sin_cos(x);
            let xd = x as f64;
            worst = worst
                .max((s as f64 - xd.sin()).abs())
                .max((c as f64 - xd.cos()).abs());
            x += 0.000_731;
        }
        assert!(worst < 4e-7, "worst abs error {worst}");
    }

    #[test]
    fn quadrant_bits_agree_with_the_rounded_integer() {
        // The two low bits of `q` and of `q + 1` (all `sin_cos` reads), from the rounding's
        // bits and from `q as i32`, over |y| < 2^21 on a dense grid and at every rounding
        // boundary near the ends of the range sin_cos is used on.
        let check = |y: f32| {
            let shifted = y + ROUND_MAGIC;
            let q = (shifted - ROUND_MAGIC) as i32;
            let b = quadrant_bits(shifted);
            assert_eq!(b & 3, q & 3, "y={y}");
            assert_eq!(b.wrapping_add(1) & 2, q.wrapping_add(1) & 2, "y={y}");
        };
        let mut y = -2_097_152.0f32;
        while y < 2_097_152.0 {
            check(y);
            y += 0.713;
        }
        for k in -2_000..2_000 {
            let h = k as f32 + 0.5;
            for y in [h, h.next_up(), h.next_down(), k as f32, (k as f32).next_down()] {
                check(y);
            }
        }
        check(0.0);
        check(-0.0);
    }

    #[test]
    fn tan_matches_libm_on_steering_range() {
        let mut x = -1.2f32;
        while x < 1.2 {
            let e = (tan(x) as f64 - (x as f64).tan()).abs() / (1.0 + (x as f64).tan().abs());
            assert!(e < 1e-6, "x={x} rel err {e}");
            x += 0.0013;
        }
    }

    #[test]
    fn wrap_and_round() {
        assert_eq!(round_nearest(2.5), 2.0);
        assert_eq!(round_nearest(-1.6), -2.0);
        for x in [-10.0f32, -3.5, 0.0, 3.2, 7.0, 100.0] {
            let w = wrap_angle(x);
            assert!((-PI - 1e-5..=PI + 1e-5).contains(&w), "{x} -> {w}");
            let back = ((x - w) / TAU).round() * TAU;
            assert!((x - w - back).abs() < 1e-4);
        }
    }

    #[test]
    fn horizon_response_shape() {
        let inv = 1.0 / 30.0;
        assert_eq!(horizon_response(0.0, inv), 1.0);
        assert!((horizon_response(15.0, inv) - 0.5).abs() < 1e-6);
        assert!((horizon_response(-15.0, inv) + 0.5).abs() < 1e-6);
        assert_eq!(horizon_response(30.0, inv), 0.0);
        assert_eq!(horizon_response(-45.0, inv), 0.0);
    }

    #[test]
    fn eight_lane_functions_equal_the_scalar_ones_bitwise() {
        // The world's cached tan(psi) comes from either (`Chunk::refresh_vehicle`, `integrate`).
        let mut x = -60.0f32;
        while x < 60.0 {
            let v = F8(std::array::from_fn(|l| x + l as f32 * 0.013_7));
            let (s8, c8) = sin_cos8(v);
            let (t8, w8, k8) = (tan8(v), wrap_angle8(v), clamp8(v, -1.0, 2.5));
            for l in 0..crate::LANES {
                let (s, c) = sin_cos(v.0[l]);
                assert_eq!(s8.0[l].to_bits(), s.to_bits(), "sin {}", v.0[l]);
                assert_eq!(c8.0[l].to_bits(), c.to_bits(), "cos {}", v.0[l]);
                assert_eq!(t8.0[l].to_bits(), tan(v.0[l]).to_bits());
                assert_eq!(w8.0[l].to_bits(), wrap_angle(v.0[l]).to_bits());
                assert_eq!(k8.0[l].to_bits(), clamp(v.0[l], -1.0, 2.5).to_bits());
            }
            x += 0.377;
        }
    }
}
