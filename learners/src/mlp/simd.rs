//! The x86-64 kernels. Each keeps, per output row, exactly [`dot`]'s operations in its order:
//! lane `k` of the row's 8-lane accumulator sums `w[8c + k] * x[8c + k]` (separate multiply and
//! add, never fused) over chunks `c` in order, a scalar tail `s` runs from `0.0` over the last
//! `i % 8` elements, and the result is `s + ((a0 + a4) + (a1 + a5)) + ((a2 + a6) + (a3 + a7))`.
//! Several rows share each load of `x`, and their final reductions run side by side in
//! registers (row `r` in lane `r`), lane-wise the same additions.

use std::arch::x86_64::*;

use super::dot;

/// The scalar tails `s` of rows `p[r]` (`[body, i)`), as `dot` sums them.
///
/// # Safety
/// Every `p[r]` and `x` point at `i` readable values.
#[inline(always)]
unsafe fn tails<const R: usize>(p: &[*const f32; R], x: *const f32, body: usize, i: usize) -> [f32; R] {
    let mut s = [0.0f32; R];
    if body < i {
        for (s, &row) in s.iter_mut().zip(p) {
            let mut t = 0.0f32;
            for k in body..i {
                // SAFETY: k < i.
                t += unsafe { *row.add(k) * *x.add(k) };
            }
            *s = t;
        }
    }
    s
}

/// `dot`'s eight lane accumulators for each row `p[r]` over the first `body` values (a
/// multiple of 8): lane k of register r sums `p[r][8c + k] * x[8c + k]` over chunks c in
/// order, a separate multiply and add as in `dot`.
///
/// # Safety
/// Every `p[r]` and `x` point at `body` readable values; the CPU has AVX2.
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn lanes_avx2<const R: usize>(p: &[*const f32; R], x: *const f32, body: usize) -> [__m256; R] {
    let mut a = [_mm256_setzero_ps(); R];
    let mut c = 0;
    while c < body {
        // SAFETY: c + 8 <= body.
        unsafe {
            let xv = _mm256_loadu_ps(x.add(c));
            for r in 0..R {
                a[r] = _mm256_add_ps(a[r], _mm256_mul_ps(_mm256_loadu_ps(p[r].add(c)), xv));
            }
        }
        c += 8;
    }
    a
}

/// `dot(row p[r], x)` in lane `r` for eight rows of `i` values.
///
/// # Safety
/// Every `p[r]` and `x` point at `i` readable values; the CPU has AVX2.
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn rows8_avx2(p: [*const f32; 8], x: *const f32, i: usize) -> __m256 {
    let body = i - i % 8;
    // SAFETY: forwarded.
    let a = unsafe { lanes_avx2(&p, x, body) };
    // SAFETY: forwarded.
    let s = unsafe { tails(&p, x, body, i) };
    // u_r = [a_r[k] + a_r[k + 4]; k < 4]; rows r and r + 4 share a register.
    let u = |r: usize| {
        _mm256_add_ps(
            _mm256_permute2f128_ps::<0x20>(a[r], a[r + 4]),
            _mm256_permute2f128_ps::<0x31>(a[r], a[r + 4]),
        )
    };
    // [P0, Q0, P1, Q1 | P4, Q4, P5, Q5] with P = u[0] + u[1], Q = u[2] + u[3] per row.
    let h01 = _mm256_hadd_ps(u(0), u(1));
    let h23 = _mm256_hadd_ps(u(2), u(3));
    let pp = _mm256_shuffle_ps::<0b10_00_10_00>(h01, h23);
    let qq = _mm256_shuffle_ps::<0b11_01_11_01>(h01, h23);
    // SAFETY: `s` holds 8 values.
    let s = unsafe { _mm256_loadu_ps(s.as_ptr()) };
    _mm256_add_ps(_mm256_add_ps(s, pp), qq)
}

/// `dot(row p[r], x)` in lane `r` for four rows of `i` values.
///
/// # Safety
/// Every `p[r]` and `x` point at `i` readable values; the CPU has AVX2.
#[target_feature(enable = "avx2")]
#[inline]
pub(super) unsafe fn rows4_avx2(p: [*const f32; 4], x: *const f32, i: usize) -> __m128 {
    let body = i - i % 8;
    // SAFETY: forwarded.
    let a = unsafe { lanes_avx2(&p, x, body) };
    // SAFETY: forwarded.
    let s = unsafe { tails(&p, x, body, i) };
    let u = |r: usize| {
        _mm256_add_ps(
            _mm256_permute2f128_ps::<0x20>(a[r], a[r + 2]),
            _mm256_permute2f128_ps::<0x31>(a[r], a[r + 2]),
        )
    };
    // [P0, Q0, P1, Q1 | P2, Q2, P3, Q3].
    let h = _mm256_hadd_ps(u(0), u(1));
    let (lo, hi) = (_mm256_castps256_ps128(h), _mm256_extractf128_ps::<1>(h));
    let pp = _mm_shuffle_ps::<0b10_00_10_00>(lo, hi);
    let qq = _mm_shuffle_ps::<0b11_01_11_01>(lo, hi);
    // SAFETY: `s` holds 4 values.
    let s = unsafe { _mm_loadu_ps(s.as_ptr()) };
    _mm_add_ps(_mm_add_ps(s, pp), qq)
}

/// `dot(row p[r], x)` in lane `r` for four rows of `i` values, in 4-wide registers (lanes
/// `0..4` and `4..8` of each row's accumulator in two registers).
///
/// # Safety
/// Every `p[r]` and `x` point at `i` readable values.
#[target_feature(enable = "sse2")]
#[inline]
pub(super) unsafe fn rows4_sse2(p: [*const f32; 4], x: *const f32, i: usize) -> __m128 {
    let body = i - i % 8;
    let zero = _mm_setzero_ps();
    let (mut lo, mut hi) = ([zero; 4], [zero; 4]);
    let mut c = 0;
    while c < body {
        // SAFETY: c + 8 <= body <= i.
        unsafe {
            let xl = _mm_loadu_ps(x.add(c));
            let xh = _mm_loadu_ps(x.add(c + 4));
            for r in 0..4 {
                lo[r] = _mm_add_ps(lo[r], _mm_mul_ps(_mm_loadu_ps(p[r].add(c)), xl));
                hi[r] = _mm_add_ps(hi[r], _mm_mul_ps(_mm_loadu_ps(p[r].add(c + 4)), xh));
            }
        }
        c += 8;
    }
    // SAFETY: forwarded.
    let s = unsafe { tails(&p, x, body, i) };
    let u: [__m128; 4] = std::array::from_fn(|r| _mm_add_ps(lo[r], hi[r]));
    // Transpose: t_k = [u_0[k], u_1[k], u_2[k], u_3[k]].
    let (e01, e23) = (_mm_unpacklo_ps(u[0], u[1]), _mm_unpacklo_ps(u[2], u[3]));
    let (f01, f23) = (_mm_unpackhi_ps(u[0], u[1]), _mm_unpackhi_ps(u[2], u[3]));
    let (t0, t1) = (_mm_movelh_ps(e01, e23), _mm_movehl_ps(e23, e01));
    let (t2, t3) = (_mm_movelh_ps(f01, f23), _mm_movehl_ps(f23, f01));
    // SAFETY: `s` holds 4 values.
    let s = unsafe { _mm_loadu_ps(s.as_ptr()) };
    _mm_add_ps(_mm_add_ps(s, _mm_add_ps(t0, t1)), _mm_add_ps(t2, t3))
}

/// `rows` (at most `R`) consecutive rows from `j`: the last one repeated to fill `R` lanes.
///
/// # Safety
/// `1 <= rows`, rows `j..j + rows` of `w` (`i` values each) exist.
#[inline(always)]
unsafe fn row_ptrs<const R: usize>(w: *const f32, i: usize, j: usize, rows: usize) -> [*const f32; R] {
    // SAFETY: every index is below `j + rows`.
    std::array::from_fn(|r| unsafe { w.add((j + r.min(rows - 1)) * i) })
}

/// `act(bias[j + r] + d[r])` into `out[j + r]` for `r < rows` (a partial block).
///
/// # Safety
/// `out` and `bias` hold `j + rows` values.
#[inline(always)]
unsafe fn store_partial(d: &[f32], bias: &[f32], out: *mut f32, j: usize, rows: usize, relu: bool) {
    for r in 0..rows {
        let v = bias[j + r] + d[r];
        // SAFETY: j + r < j + rows.
        unsafe { *out.add(j + r) = if relu { v.max(0.0) } else { v } };
    }
}

/// [`super::affine_with`] with AVX2: eight rows per pass, then four, then one.
///
/// # Safety
/// `w` holds `o` rows of `i`, `bias` `o`, `x` `n * i` and `out` `n * o` values; `i, o >= 1`;
/// the CPU has AVX2.
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn affine_avx2(
    w: &[f32],
    bias: &[f32],
    i: usize,
    o: usize,
    x: &[f32],
    n: usize,
    out: &mut [f32],
    relu: bool,
) {
    debug_assert!(w.len() >= o * i && bias.len() >= o && x.len() >= n * i && out.len() >= n * o);
    let act8 = |v: __m256| {
        if relu {
            _mm256_max_ps(v, _mm256_setzero_ps())
        } else {
            v
        }
    };
    let act4 = |v: __m128| if relu { _mm_max_ps(v, _mm_setzero_ps()) } else { v };
    let (pw, pb) = (w.as_ptr(), bias.as_ptr());
    // Row blocks outside, samples inside: a block of W (8 rows, a few KB) stays in L1 while
    // every sample passes through it, instead of all of W streaming from L2 per sample
    // (a 98 x 256 layer is 100 KB). Each output's arithmetic is the same either way.
    let mut j = 0;
    while j + 8 <= o {
        // SAFETY (whole loop): rows j..j + 8 exist; sample `b < n` has `i` inputs and `o`
        // outputs.
        unsafe {
            let p = row_ptrs(pw, i, j, 8);
            let bj = _mm256_loadu_ps(pb.add(j));
            for b in 0..n {
                let d = rows8_avx2(p, x.as_ptr().add(b * i), i);
                _mm256_storeu_ps(out.as_mut_ptr().add(b * o + j), act8(_mm256_add_ps(bj, d)));
            }
        }
        j += 8;
    }
    let rest = o - j;
    if rest == 0 {
        return;
    }
    for b in 0..n {
        // SAFETY (whole loop): as above; every row index stays below `o`.
        unsafe {
            let xb = x.as_ptr().add(b * i);
            let ob = out.as_mut_ptr().add(b * o);
            if rest > 4 {
                let mut d = [0.0f32; 8];
                _mm256_storeu_ps(d.as_mut_ptr(), rows8_avx2(row_ptrs(pw, i, j, rest), xb, i));
                store_partial(&d, bias, ob, j, rest, relu);
            } else if rest == 4 {
                let d = rows4_avx2(row_ptrs(pw, i, j, 4), xb, i);
                _mm_storeu_ps(ob.add(j), act4(_mm_add_ps(_mm_loadu_ps(pb.add(j)), d)));
            } else if rest > 1 {
                let mut d = [0.0f32; 4];
                _mm_storeu_ps(d.as_mut_ptr(), rows4_avx2(row_ptrs(pw, i, j, rest), xb, i));
                store_partial(&d, bias, ob, j, rest, relu);
            } else {
                let row = std::slice::from_raw_parts(pw.add(j * i), i);
                let d = [dot(row, std::slice::from_raw_parts(xb, i))];
                store_partial(&d, bias, ob, j, 1, relu);
            }
        }
    }
}

/// [`super::affine_with`] with SSE2: four rows per pass, then one.
///
/// # Safety
/// `w` holds `o` rows of `i`, `bias` `o`, `x` `n * i` and `out` `n * o` values; `i, o >= 1`.
#[target_feature(enable = "sse2")]
#[allow(clippy::too_many_arguments)]
pub(super) unsafe fn affine_sse2(
    w: &[f32],
    bias: &[f32],
    i: usize,
    o: usize,
    x: &[f32],
    n: usize,
    out: &mut [f32],
    relu: bool,
) {
    debug_assert!(w.len() >= o * i && bias.len() >= o && x.len() >= n * i && out.len() >= n * o);
    let act4 = |v: __m128| if relu { _mm_max_ps(v, _mm_setzero_ps()) } else { v };
    let (pw, pb) = (w.as_ptr(), bias.as_ptr());
    for b in 0..n {
        // SAFETY (whole loop): as in `affine_avx2`.
        unsafe {
            let xb = x.as_ptr().add(b * i);
            let ob = out.as_mut_ptr().add(b * o);
            let mut j = 0;
            while j + 4 <= o {
                let d = rows4_sse2(row_ptrs(pw, i, j, 4), xb, i);
                _mm_storeu_ps(ob.add(j), act4(_mm_add_ps(_mm_loadu_ps(pb.add(j)), d)));
                j += 4;
            }
            let xs = std::slice::from_raw_parts(xb, i);
            let mut d = [0.0f32; 3];
            for (k, d) in d.iter_mut().enumerate().take(o - j) {
                *d = dot(std::slice::from_raw_parts(pw.add((j + k) * i), i), xs);
            }
            store_partial(&d, bias, ob, j, o - j, relu);
        }
    }
}
