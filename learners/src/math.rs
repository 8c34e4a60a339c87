//! `tanh` and `exp` for f32 in plain IEEE arithmetic, so that a policy's output and the learned
//! prior have the same bits on every machine.
//!
//! `f32::tanh` and `f32::exp` call the C library's `tanhf` and `expf`, and C libraries differ:
//! Debian 12's glibc 2.36 (this project's machines) computes `tanhf` by Sun's fdlibm algorithm
//! through `expm1f`, and glibc's current sources compute `expm1f` by CORE-MATH's correctly
//! rounded algorithm instead; glibc's `expf` has a copy compiled with fused multiply-adds that
//! it picks at load time on CPUs with FMA, and other systems differ again. So a shipped
//! actor's control, the prior's probabilities, and through them Table 1, depended on the
//! system's library and even on the CPU. The functions here are those algorithms written out
//! (no fused operation where the library had none, `mul_add` where its FMA copy fuses), so
//! they give the bits of Debian 12's glibc 2.36 on an FMA machine for every input: checked
//! over all 2^32 inputs by the ignored tests `*_is_the_system_*_on_every_input` (which are
//! expected to fail on another library), and always by golden hashes of many inputs. (The
//! golden values were read at run time: rustc folded `f32::exp` of a constant to other bits
//! than the library's, 0x56fc9f1b against 0x56fc9f1c for `f32::from_bits(0x4202422f)`.)
//!
//! [`tanh`] (fdlibm's `s_tanhf.c` and `s_expm1f.c`): for `|x| >= 22`, `+-1`; for
//! `1 <= |x| < 22`, `1 - 2 / (expm1(2|x|) + 2)`; below, `-t / (t + 2)` with
//! `t = expm1(-2|x|)`; the sign restored last. `expm1` reduces its argument by `k ln 2`
//! (`ln 2` in two parts), evaluates a rational approximation through a degree-5 polynomial in
//! `x^2 / 2`, and scales by `2^k`. At the library's cost: 82 instructions a call against 90
//! (callgrind of a tuned evaluation).
//!
//! [`exp`] (the ARM optimized-routines `expf` that glibc ships since 2.27): in f64,
//! `x = (k + r) ln2 / 32` with `k` an integer and `|r| <= 1/2`, `exp(x) = 2^(k / 32) 2^(r / 32)`,
//! the first factor from a 32-entry table of `2^(i / 32)` with `k / 32`'s integer part added to
//! its exponent, the second a cubic in `r`, one rounding to f32 at the end.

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

/// `bits(2^(i / 32)) - (i << 47)`, each power correctly rounded (test
/// `exp_table_is_two_to_the_i_over_32`): adding `k << 47` to entry `k % 32` makes `2^(k / 32)`.
const EXP_TABLE: [u64; 32] = [
    0x3ff0000000000000,
    0x3fefd9b0d3158574,
    0x3fefb5586cf9890f,
    0x3fef9301d0125b51,
    0x3fef72b83c7d517b,
    0x3fef54873168b9aa,
    0x3fef387a6e756238,
    0x3fef1e9df51fdee1,
    0x3fef06fe0a31b715,
    0x3feef1a7373aa9cb,
    0x3feedea64c123422,
    0x3feece086061892d,
    0x3feebfdad5362a27,
    0x3feeb42b569d4f82,
    0x3feeab07dd485429,
    0x3feea47eb03a5585,
    0x3feea09e667f3bcd,
    0x3fee9f75e8ec5f74,
    0x3feea11473eb0187,
    0x3feea589994cce13,
    0x3feeace5422aa0db,
    0x3feeb737b0cdc5e5,
    0x3feec49182a3f090,
    0x3feed503b23e255d,
    0x3feee89f995ad3ad,
    0x3feeff76f2fb5e47,
    0x3fef199bdd85529c,
    0x3fef3720dcef9069,
    0x3fef5818dcfba487,
    0x3fef7c97337b9b5f,
    0x3fefa4afa2a490da,
    0x3fefd0765b6e4540,
];

/// `exp(x)`, bitwise glibc 2.36's `expf` on a CPU with FMA; see the module docs.
#[inline]
pub fn exp(x: f32) -> f32 {
    const INV_LN2_32: f64 = f64::from_bits(0x4047_1547_652b_82fe); // 32 / ln 2
    const SHIFT: f64 = f64::from_bits(0x4338_0000_0000_0000); // 1.5 * 2^52: rounds to an integer
    // 2^(r / 32) ~ 1 + C2 r + C1 r^2 + C0 r^3
    const C0: f64 = f64::from_bits(0x3ebc_6af8_4b91_2394);
    const C1: f64 = f64::from_bits(0x3f2e_bfce_50fa_c4f3);
    const C2: f64 = f64::from_bits(0x3f96_2e42_ff0c_52d6);
    let bits = x.to_bits();
    if (bits >> 20) & 0x7ff >= 0x42b {
        // |x| >= 88, or NaN
        if bits == f32::NEG_INFINITY.to_bits() {
            return 0.0;
        }
        if (bits >> 20) & 0x7ff >= 0x7f8 {
            return x + x; // +inf, NaN
        }
        if x > f32::from_bits(0x42b1_7217) {
            return f32::INFINITY; // overflow
        }
        if x < f32::from_bits(0xc2cf_f1b4) {
            return 0.0; // underflow
        }
        if x < f32::from_bits(0xc2ce_8ecf) {
            return f32::from_bits(1); // the library's "may underflow" value, 2^-149
        }
    }
    let xd = x as f64;
    // The library's FMA copy fuses the product into both of its uses.
    let kd = INV_LN2_32.mul_add(xd, SHIFT);
    let ki = kd.to_bits();
    let kd = kd - SHIFT;
    let r = INV_LN2_32.mul_add(xd, -kd);
    let s = f64::from_bits(EXP_TABLE[(ki % 32) as usize].wrapping_add(ki << 47));
    let z = C0.mul_add(r, C1);
    let r2 = r * r;
    let y = C2.mul_add(r, 1.0);
    let y = z.mul_add(r2, y);
    (y * s) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// FNV-1a over the output bits of `f` at every 64th bit pattern of the non-negative floats
    /// below `top`, and their negatives.
    fn hash_of(f: impl Fn(f32) -> f32, top: f32) -> u64 {
        let mut h = 0xcbf2_9ce4_8422_2325u64;
        for b in (0..top.to_bits()).step_by(64) {
            for x in [f32::from_bits(b), -f32::from_bits(b)] {
                for byte in f(x).to_bits().to_le_bytes() {
                    h = (h ^ byte as u64).wrapping_mul(0x0100_0000_01b3);
                }
            }
        }
        h
    }

    /// Golden: the hash of glibc 2.36's `tanhf` (Debian 12, x86-64) at 34 M inputs below 22 in
    /// magnitude, where `tanh` does its work. (At every 4096th pattern instead, a one-ulp
    /// change of Q1, which changes 246 outputs, went unseen.)
    #[test]
    fn tanh_has_glibc_2_36_bits() {
        assert_eq!(hash_of(tanh, 22.0), 0xdab7_7b07_cb2c_8879);
    }

    /// Golden: the hash of glibc 2.36's `expf` on an FMA CPU at 35 M inputs below 105 in
    /// magnitude (past both overflow and underflow), and the two inputs of all 2^32 where its
    /// copy without FMA differs (which the hash does not sample).
    #[test]
    fn exp_has_glibc_2_36_bits() {
        assert_eq!(hash_of(exp, 105.0), 0xba57_f77b_0b66_64f2);
        assert_eq!(exp(f32::from_bits(0x4202_422f)).to_bits(), 0x56fc_9f1c);
        assert_eq!(exp(f32::from_bits(0xc27c_65d9)).to_bits(), 0x11fa_2993);
    }

    /// Within `ulp` of `f64`'s function over a sweep of inputs, and `odd` where asked.
    fn assert_accurate(f: impl Fn(f32) -> f32, exact: impl Fn(f64) -> f64, top: f32, ulp: u32, odd: bool) {
        let mut worst = 0u32;
        for b in (0..top.to_bits()).step_by(997) {
            for x in [f32::from_bits(b), -f32::from_bits(b)] {
                let y = f(x);
                if odd {
                    assert_eq!((-y).to_bits(), f(-x).to_bits(), "odd at {x:e}");
                }
                let e = exact(x as f64) as f32;
                worst = worst.max(y.to_bits().abs_diff(e.to_bits()));
            }
        }
        assert!(worst <= ulp, "worst error {worst} ulp");
    }

    #[test]
    fn tanh_is_accurate_odd_and_special() {
        assert_accurate(tanh, f64::tanh, f32::MAX, 2, true);
        assert_eq!(tanh(f32::INFINITY), 1.0);
        assert_eq!(tanh(f32::NEG_INFINITY), -1.0);
        assert!(tanh(f32::NAN).is_nan());
        assert_eq!(tanh(0.0).to_bits(), 0.0f32.to_bits());
        assert_eq!(tanh(-0.0).to_bits(), (-0.0f32).to_bits());
        assert_eq!(tanh(30.0), 1.0);
        assert_eq!(tanh(f32::MIN_POSITIVE), f32::MIN_POSITIVE);
    }

    #[test]
    fn exp_is_accurate_and_special() {
        // Away from the subnormal results, where an ulp is relatively coarse.
        assert_accurate(exp, f64::exp, 87.0, 1, false);
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-0.0), 1.0);
        assert_eq!(exp(f32::INFINITY), f32::INFINITY);
        assert_eq!(exp(f32::NEG_INFINITY).to_bits(), 0.0f32.to_bits());
        assert!(exp(f32::NAN).is_nan());
        assert_eq!(exp(89.0), f32::INFINITY);
        assert_eq!(exp(-110.0).to_bits(), 0.0f32.to_bits());
    }

    #[test]
    fn exp_table_is_two_to_the_i_over_32() {
        for i in 0..32u64 {
            let entry = f64::from_bits(EXP_TABLE[i as usize].wrapping_add(i << 47));
            let libm = (i as f64 / 32.0).exp2();
            assert!(entry.to_bits().abs_diff(libm.to_bits()) <= 1, "entry {i}");
        }
        // Two entries exactly: 2^0 and 2^(1/2), a correctly rounded square root.
        assert_eq!(f64::from_bits(EXP_TABLE[0]), 1.0);
        assert_eq!(f64::from_bits(EXP_TABLE[16].wrapping_add(16 << 47)), 2f64.sqrt());
    }

    /// Every one of the 2^32 inputs of `ours` against this system's `libm`, on two threads.
    fn assert_system_equal(ours: fn(f32) -> f32, libm: fn(f32) -> f32) {
        let bad: Vec<u32> = std::thread::scope(|s| {
            let halves: Vec<_> = [0u32, 1]
                .into_iter()
                .map(|h| {
                    s.spawn(move || {
                        let mut bad = Vec::new();
                        for b in (h << 31)..=((h << 31) | 0x7fff_ffff) {
                            let x = f32::from_bits(b);
                            let (a, l) = (ours(x), libm(x));
                            if a.to_bits() != l.to_bits() && !(a.is_nan() && l.is_nan()) {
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

    /// Passes on glibc 2.36 (about 15 s on two cores); expected to fail on a library that
    /// computes `tanhf` otherwise. `cargo test --release -p tamp-learners
    /// is_the_system -- --ignored`.
    #[test]
    #[ignore]
    fn tanh_is_the_system_tanhf_on_every_input() {
        assert_system_equal(tanh, f32::tanh);
    }

    /// As above, for `expf` (glibc 2.36 on a CPU with FMA).
    #[test]
    #[ignore]
    fn exp_is_the_system_expf_on_every_input() {
        assert_system_equal(exp, f32::exp);
    }
}
