//! `tanh` for f32 in plain IEEE arithmetic, so that a policy's output has the same bits on
//! every machine.
//!
//! `f32::tanh` calls the C library's `tanhf`, and C libraries differ: Debian 12's glibc 2.36
//! (this project's machines) computes it by Sun's fdlibm algorithm through `expm1f`, glibc's
//! current sources compute `expm1f` by CORE-MATH's correctly rounded algorithm instead, other
//! systems otherwise again; so a shipped actor's control, and through it Table 1, depended on
//! the system's library.
//! [`tanh`] is the fdlibm algorithm written out in f32 operations (no fused multiply-add), so it
//! gives glibc 2.36's bits for every input (checked over all 2^32 of them by the ignored test
//! `tanh_is_the_system_tanhf_on_every_input`, and always by a golden hash of 34 M of them), at
//! the library's cost (82 instructions a call against 90, callgrind of a tuned evaluation).
//!
//! The algorithm (fdlibm's `s_tanhf.c` and `s_expm1f.c`): for `|x| >= 22`, `+-1`; for
//! `1 <= |x| < 22`, `1 - 2 / (expm1(2|x|) + 2)`; below, `-t / (t + 2)` with
//! `t = expm1(-2|x|)`; the sign restored last. `expm1` reduces its argument by `k ln 2`
//! (`ln 2` in two parts), evaluates a rational approximation through a degree-5 polynomial in
//! `x^2 / 2`, and scales by `2^k`.

/// `tanh(x)`, bitwise fdlibm's (glibc 2.36's `tanhf`); see the module docs.
#[inline]
pub fn tanh(x: f32) -> f32 {
    let bits = x.to_bits();
    let ix = bits & 0x7fff_ffff;
    let positive = bits >> 31 == 0;
    if ix >= 0x7f80_0000 {
        // +-inf gives +-1; NaN stays NaN.
        return if positive { 1.0 / x + 1.0 } else { 1.0 / x - 1.0 };
    }
    let z = if ix < 0x41b0_0000 {
        // |x| < 22
        if ix == 0 {
            return x; // +-0
        }
        if ix < 0x2400_0000 {
            // |x| < 2^-55: tanh(x) = x to within rounding
            return x * (1.0 + x);
        }
        let ax = f32::from_bits(ix);
        if ix >= 0x3f80_0000 {
            // |x| >= 1
            let t = expm1(2.0 * ax);
            1.0 - 2.0 / (t + 2.0)
        } else {
            let t = expm1(-2.0 * ax);
            -t / (t + 2.0)
        }
    } else {
        1.0 - 1.0e-30
    };
    if positive { z } else { -z }
}

/// `exp(x) - 1`, bitwise fdlibm's `expm1f`, for the arguments `tanh` gives it: finite, with
/// `2^-54 <= |x| < 44`.
#[inline(always)]
fn expm1(x: f32) -> f32 {
    const LN2_HI: f32 = f32::from_bits(0x3f31_7180); // 6.9313812256e-01
    const LN2_LO: f32 = f32::from_bits(0x3717_f7d1); // 9.0580006145e-06
    const INV_LN2: f32 = f32::from_bits(0x3fb8_aa3b); // 1.4426950216e+00
    const Q1: f32 = f32::from_bits(0xbd08_8889); // -3.3333335072e-02
    const Q2: f32 = f32::from_bits(0x3ad0_0d01); // 1.5873016091e-03
    const Q3: f32 = f32::from_bits(0xb8a6_70cd); // -7.9365076090e-05
    const Q4: f32 = f32::from_bits(0x3686_7e54); // 4.0082177293e-06
    const Q5: f32 = f32::from_bits(0xb457_edbb); // -2.0109921195e-07
    const TINY: f32 = 1.0e-30;
    let bits = x.to_bits();
    let negative = bits >> 31 != 0;
    let hx = bits & 0x7fff_ffff;
    if hx >= 0x4195_b844 && negative {
        // x <= -27 ln 2: -1 to within rounding
        return TINY - 1.0;
    }
    // Argument reduction: x = k ln2 + (hi - lo), c the rounding error of hi - lo.
    let (x, c, k) = if hx > 0x3eb1_7218 {
        // |x| > ln2 / 2
        let (hi, lo, k) = if hx < 0x3f85_1592 {
            // and |x| < 1.5 ln2
            if negative {
                (x + LN2_HI, -LN2_LO, -1)
            } else {
                (x - LN2_HI, LN2_LO, 1)
            }
        } else {
            let k = (INV_LN2 * x + if negative { -0.5 } else { 0.5 }) as i32;
            let t = k as f32;
            (x - t * LN2_HI, t * LN2_LO, k)
        };
        let r = hi - lo;
        (r, (hi - r) - lo, k)
    } else if hx < 0x3300_0000 {
        // |x| < 2^-25: x itself (x + huge - huge, the inexact flag's way, is x)
        return x;
    } else {
        (x, 0.0, 0)
    };
    let hfx = 0.5 * x;
    let hxs = x * hfx;
    let r1 = 1.0 + hxs * (Q1 + hxs * (Q2 + hxs * (Q3 + hxs * (Q4 + hxs * Q5))));
    let t = 3.0 - r1 * hfx;
    let e = hxs * ((r1 - t) / (6.0 - x * t));
    if k == 0 {
        return x - (x * e - hxs); // c is 0
    }
    let e = (x * (e - c) - c) - hxs;
    if k == -1 {
        return 0.5 * (x - e) - 0.5;
    }
    if k == 1 {
        return if x < -0.25 {
            -2.0 * (e - (x + 0.5))
        } else {
            1.0 + 2.0 * (x - e)
        };
    }
    if k <= -2 || k > 56 {
        // exp(x) - 1 as (1 - (e - x)) 2^k - 1
        let y = 1.0 - (e - x);
        return f32::from_bits(y.to_bits().wrapping_add((k as u32) << 23)) - 1.0;
    }
    if k < 23 {
        let t = f32::from_bits(0x3f80_0000 - (0x0100_0000 >> k)); // 1 - 2^-k
        let y = t - (e - x);
        f32::from_bits(y.to_bits().wrapping_add((k as u32) << 23))
    } else {
        let t = f32::from_bits(((0x7f - k) as u32) << 23); // 2^-k
        let y = (x - (e + t)) + 1.0;
        f32::from_bits(y.to_bits().wrapping_add((k as u32) << 23))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// FNV-1a over the output bits of `f` at 34 M inputs: every 64th bit pattern of the
    /// non-negative floats below 22 (and their negatives), where `tanh` does its work. (At
    /// every 4096th, a one-ulp change of Q1, which changes 246 outputs, went unseen.)
    fn hash_of(f: impl Fn(f32) -> f32) -> u64 {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        let top = 22.0f32.to_bits();
        for b in (0..top).step_by(64) {
            for x in [f32::from_bits(b), -f32::from_bits(b)] {
                for byte in f(x).to_bits().to_le_bytes() {
                    h = (h ^ byte as u64).wrapping_mul(0x0100_0000_01b3);
                }
            }
        }
        h
    }

    /// Golden: the hash of glibc 2.36's `tanhf` at those inputs (Debian 12, x86-64), the
    /// library the shipped policies' results were computed with.
    #[test]
    fn tanh_has_glibc_2_36_bits() {
        assert_eq!(hash_of(tanh), GLIBC_2_36_HASH);
    }

    const GLIBC_2_36_HASH: u64 = 0xdab7_7b07_cb2c_8879;

    /// Within 2 ulp of tanh computed in f64, odd, and right at the special values.
    #[test]
    fn tanh_is_accurate_odd_and_special() {
        let mut worst = 0u32;
        for b in (0..0x7f80_0000u32).step_by(997) {
            let x = f32::from_bits(b);
            let y = tanh(x);
            assert_eq!((-y).to_bits(), tanh(-x).to_bits(), "odd at {x:e}");
            let exact = (x as f64).tanh() as f32;
            worst = worst.max(y.to_bits().abs_diff(exact.to_bits()));
        }
        assert!(worst <= 2, "worst error {worst} ulp");
        assert_eq!(tanh(f32::INFINITY), 1.0);
        assert_eq!(tanh(f32::NEG_INFINITY), -1.0);
        assert!(tanh(f32::NAN).is_nan());
        assert_eq!(tanh(0.0).to_bits(), 0.0f32.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f32).to_bits());
        assert_eq!(tanh(30.0), 1.0);
        assert_eq!(tanh(f32::MIN_POSITIVE), f32::MIN_POSITIVE);
    }

    /// Every one of the 2^32 inputs against this system's `tanhf` (through `f32::tanh`):
    /// passes on glibc 2.36 (about a minute on two cores), and is expected to fail on a
    /// library that computes `tanhf` otherwise. `cargo test --release -p tamp-learners
    /// tanh_is_the_system -- --ignored`.
    #[test]
    #[ignore]
    fn tanh_is_the_system_tanhf_on_every_input() {
        let bad: Vec<u32> = std::thread::scope(|s| {
            let halves: Vec<_> = [0u32, 1]
                .into_iter()
                .map(|h| {
                    s.spawn(move || {
                        let mut bad = Vec::new();
                        for b in (h << 31)..=((h << 31) | 0x7fff_ffff) {
                            let x = f32::from_bits(b);
                            let (ours, libm) = (tanh(x), x.tanh());
                            if ours.to_bits() != libm.to_bits() && !(ours.is_nan() && libm.is_nan()) {
                                bad.push(b);
                            }
                        }
                        bad
                    })
                })
                .collect();
            halves
                .into_iter()
                .flat_map(|h| h.join().expect("a worker"))
                .collect()
        });
        assert!(
            bad.is_empty(),
            "{} inputs differ, the first {:x?}",
            bad.len(),
            &bad[..bad.len().min(8)]
        );
    }
}
