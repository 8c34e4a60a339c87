//! The `[LANES, FEATURES]` features of a chunk (SPEC 8), written column-wise and stored as rows.

use super::*;

impl Chunk {
    /// Writes the `[LANES, FEATURES]` block of this chunk (live lanes only). `AVX` (where the
    /// caller is compiled for AVX2, `Chunk::step_avx2`) transposes with AVX instructions.
    #[inline(always)]
    pub fn write_features<const AVX: bool>(&self, p: &Params, out: &mut [f32]) {
        self.write_features_slots::<AVX>(p, out, &self.slots());
    }

    /// `write_features` outside the step (restores, option starts, lazy refreshes), with the
    /// step's runtime dispatch: the AVX2 copy on a CPU that has it, bitwise the portable one
    /// (test `dispatched_features_equal_portable_features`). Called from code compiled for the
    /// baseline target, the portable copy cost four times the instructions (lazy refreshes in a
    /// one-thread evaluation: 5.30 G against 1.33 G, callgrind).
    pub fn write_features_dispatched(&self, p: &Params, out: &mut [f32]) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has the features `write_features_avx2` is compiled for.
            return unsafe { self.write_features_avx2(p, out) };
        }
        self.write_features::<false>(p, out)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn write_features_avx2(&self, p: &Params, out: &mut [f32]) {
        self.write_features::<true>(p, out)
    }

    /// `write_features` with `slots` read by the caller.
    #[inline(always)]
    pub(super) fn write_features_slots<const AVX: bool>(&self, p: &Params, out: &mut [f32], slots: &Slots) {
        let lay = &p.layout;
        // Neighbour selection: per role, the nearest slot (the first on ties) or -1 for none,
        // and that slot's fields, selected as the scan goes (slot 0's where there is none,
        // masked below; no predicate bits where there is none). Selecting costs one blend per
        // field and role; gathering by index afterwards cost one scalar insert per field,
        // role and lane.
        let mut best_d = [F8::splat(f32::INFINITY); 6];
        let mut n = Selection {
            best: [I8::splat(-1); 6],
            cx: [F8(self.cx[0]); 6],
            cy: [F8(self.cy[0]); 6],
            v: [F8(self.v[0]); 6],
            acc: [F8(self.acc[0]); 6],
            mask: [[0; LANES]; 6],
            stop_tick: [I8(self.stop_tick[0]); 6],
            cleared: [M8::from_flags(&self.cleared[0]); 6],
        };
        let (ex, ey) = (F8(self.cx[0]), F8(self.cy[0]));
        let mid_y = F8::splat(0.5 * (lay.box_y[0] + lay.box_y[1]));
        for j in (1..SLOTS).filter(|&j| slots.occ[j]) {
            let alive = slots.alive[j];
            let (dx, dy) = (F8(self.cx[j]) - ex, F8(self.cy[j]) - ey);
            let main = M8::eq_u8(&self.road[j], 0);
            let same = M8::eq_u8s(&self.lane[j], &self.lane[0]);
            let behind = dx.le(F8::splat(0.0));
            let left = F8(self.cy[j]).ge(mid_y);
            let d = main.select(dx.abs(), (dx * dx + dy * dy).sqrt());
            let main_same = main & same;
            let main_other = main.and_not(same);
            let cross = !main;
            let roles = [
                main_same.and_not(behind),
                main_same & behind,
                main_other.and_not(behind),
                main_other & behind,
                cross & left,
                cross.and_not(left),
            ];
            let (cx, cy, v, acc) = (F8(self.cx[j]), F8(self.cy[j]), F8(self.v[j]), F8(self.acc[j]));
            let (stop_tick, cleared) = (I8(self.stop_tick[j]), M8::from_flags(&self.cleared[j]));
            for (r, role) in roles.into_iter().enumerate() {
                let candidate = alive & role;
                if !candidate.any() {
                    continue; // in this role in no lane: nothing to update
                }
                let better = candidate & d.lt(best_d[r]);
                best_d[r] = better.select(d, best_d[r]);
                n.best[r] = better.select_i(I8::splat(j as i32), n.best[r]);
                n.cx[r] = better.select(cx, n.cx[r]);
                n.cy[r] = better.select(cy, n.cy[r]);
                n.v[r] = better.select(v, n.v[r]);
                n.acc[r] = better.select(acc, n.acc[r]);
                n.mask[r] = better.select_u(self.mask[j], n.mask[r]);
                n.stop_tick[r] = better.select_i(stop_tick, n.stop_tick[r]);
                n.cleared[r] = M8(better.select_u(cleared.0, n.cleared[r].0));
            }
        }
        // Every feature is computed for the eight lanes at once (one column per feature),
        // then the columns are transposed into the rows of `out`. The columns are built as
        // array literals, never zero-filled first: a zeroed 3 KB buffer was a `memset` call
        // in the middle of the step, and every live register spilled around it.
        let (v, psi, mask) = (F8(self.v[0]), F8(self.psi[0]), self.mask[0]);
        let lat = ey;
        let main_lane_lat = |lane: F8| lay.surface_lat[0][0] + (lane + 0.5) * lay.lane_width;
        let reference = main_lane_lat(F8::from_u8(&self.ref_lane));
        let nearest = main_lane_lat(F8::from_u8(&self.lane[0]));
        let v_ref = F8(self.v_ref);
        let a_scale = p.accel_max.max(-p.accel_min);
        const { assert!(REF_LANE_FEATURE == 2 && features::EGO == 10) };
        let ego = [
            v / p.v_max,
            v_ref / p.v_max,
            (lat - reference) / (1.5 * lay.lane_width),
            psi / p.psi_max,
            v * F8(self.tan_psi[0]) / p.wheelbase / p.max_yaw_rate,
            wrap_angle8(F8(self.theta[0])) / std::f32::consts::PI,
            F8::from_u8(&self.lane[0]),
            (lat - nearest) / (0.5 * lay.lane_width),
            F8(self.acc[0]) / a_scale,
            F8(self.steer_rate[0]) / p.psi_dot_max,
        ];
        let tick = I8(std::array::from_fn(|l| self.tick[l] as i32));
        let columns = Columns {
            ego,
            predicates: predicate_columns(&mask),
            neighbours: [
                neighbour_block(p, &n, 0, ex, ey, tick, a_scale),
                neighbour_block(p, &n, 1, ex, ey, tick, a_scale),
                neighbour_block(p, &n, 2, ex, ey, tick, a_scale),
                neighbour_block(p, &n, 3, ex, ey, tick, a_scale),
                neighbour_block(p, &n, 4, ex, ey, tick, a_scale),
                neighbour_block(p, &n, 5, ex, ey, tick, a_scale),
            ],
        };
        let col = columns.as_array();
        if self.live.iter().all(|&l| l) {
            #[cfg(target_arch = "x86_64")]
            // The detection is a cached load: kept so that no call can be unsound.
            if AVX && std::arch::is_x86_feature_detected!("avx") {
                // SAFETY: the CPU has AVX.
                unsafe { clamped_rows_avx(col, out) };
                return;
            }
            clamped_rows(col, out);
        } else {
            // The last chunk of a batch: only its live lanes have rows.
            for l in (0..LANES).filter(|&l| self.live[l]) {
                let row = &mut out[l * FEATURES..(l + 1) * FEATURES];
                for (o, x) in row.iter_mut().zip(col) {
                    *o = clamp(x.0[l], -1.0, 1.0);
                }
            }
        }
    }

    /// Lane `l`'s `REF_LANE_FEATURE` after an option start that left its nearest lane as it
    /// was (then it is the only feature the start changes), by `write_features`' arithmetic:
    /// the same f32 operations, so the same bits as a full rewrite (tested).
    pub(crate) fn ref_lane_feature(&self, p: &Params, l: usize) -> f32 {
        let lay = &p.layout;
        let reference = lay.surface_lat[0][0] + (self.ref_lane[l] as f32 + 0.5) * lay.lane_width;
        clamp((self.cy[0][l] - reference) / (1.5 * lay.lane_width), -1.0, 1.0)
    }
}

/// Writes the feature columns (one `F8` per feature, one lane per world), clamped to
/// [-1, 1], as the eight rows of `out`: `out[l * FEATURES + f] = clamp(col[f].0[l])`.
/// The transpose is pure data movement, so every instruction set gives the same bits. On
/// x86-64 it runs as 4x4 SSE transposes (SSE is baseline there, so the portable copy of the
/// step can use it; the AVX2 copy uses `clamped_rows_avx`): a quarter of the stores and none
/// of the lane extracts of the scalar loop,
/// which took a fifth of the step. The clamp is done here, four columns at a time, because
/// a separate clamp loop over all 96 columns was loop-vectorised across columns into a
/// mess of shuffles (another tenth of the step).
#[inline(always)]
fn clamped_rows(col: &[F8; FEATURES], out: &mut [f32]) {
    let out = &mut out[..LANES * FEATURES];
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_loadu_ps, _mm_movehl_ps, _mm_movelh_ps, _mm_storeu_ps};
        use std::arch::x86_64::{_mm_unpackhi_ps, _mm_unpacklo_ps};
        const { assert!(FEATURES.is_multiple_of(4) && LANES == 8) };
        for f in (0..FEATURES).step_by(4) {
            for half in [0, 4] {
                // SAFETY: every pointer is in bounds: `half + 4 <= LANES` floats of a column,
                // and `f + 4 <= FEATURES` floats of a row of `out` (length checked above).
                let c: [F8; 4] = std::array::from_fn(|i| clamp8(col[f + i], -1.0, 1.0));
                unsafe {
                    let r: [_; 4] = std::array::from_fn(|i| _mm_loadu_ps(c[i].0.as_ptr().add(half)));
                    let lo01 = _mm_unpacklo_ps(r[0], r[1]); // f0l0 f1l0 f0l1 f1l1
                    let lo23 = _mm_unpacklo_ps(r[2], r[3]);
                    let hi01 = _mm_unpackhi_ps(r[0], r[1]); // f0l2 f1l2 f0l3 f1l3
                    let hi23 = _mm_unpackhi_ps(r[2], r[3]);
                    let rows = [
                        _mm_movelh_ps(lo01, lo23),
                        _mm_movehl_ps(lo23, lo01),
                        _mm_movelh_ps(hi01, hi23),
                        _mm_movehl_ps(hi23, hi01),
                    ];
                    for (i, row) in rows.into_iter().enumerate() {
                        _mm_storeu_ps(out.as_mut_ptr().add((half + i) * FEATURES + f), row);
                    }
                }
            }
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    for (l, row) in out.chunks_exact_mut(FEATURES).enumerate() {
        for (o, x) in row.iter_mut().zip(col) {
            *o = clamp(x.0[l], -1.0, 1.0);
        }
    }
}

/// `clamped_rows` as 8x8 AVX transposes, for the AVX2 copy of the step: half the shuffles,
/// loads and stores of the 4x4 SSE ones, and the same data movement, so the same bits. A
/// function of its own with the feature enabled (and no closures, which would not inherit it),
/// so the intrinsics inline into it; the step calls it once per chunk.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn clamped_rows_avx(col: &[F8; FEATURES], out: &mut [f32]) {
    use std::arch::x86_64::*;
    let out = &mut out[..LANES * FEATURES];
    const { assert!(FEATURES.is_multiple_of(8) && LANES == 8) };
    let (lo, hi) = (_mm256_set1_ps(-1.0), _mm256_set1_ps(1.0));
    let mut f = 0;
    while f < FEATURES {
        // SAFETY (whole block): the caller runs on AVX; every pointer is in bounds (eight
        // floats of a column; `f + 8 <= FEATURES` floats of a row of `out`).
        unsafe {
            // `clamp8`: x < lo ? lo : x, then x > hi ? hi : x. `maxps(a, b)` is `a > b ? a : b`
            // and `minps(a, b)` is `a < b ? a : b`, each returning `b` where the compare is false
            // (NaN included), so `max(lo, x)` and `min(hi, x)` are exactly those selects in half
            // the instructions of compare-and-blend.
            let mut c = [_mm256_setzero_ps(); 8];
            for i in 0..8 {
                let x = _mm256_loadu_ps(col[f + i].0.as_ptr());
                c[i] = _mm256_min_ps(hi, _mm256_max_ps(lo, x));
            }
            let t0 = _mm256_unpacklo_ps(c[0], c[1]);
            let t1 = _mm256_unpackhi_ps(c[0], c[1]);
            let t2 = _mm256_unpacklo_ps(c[2], c[3]);
            let t3 = _mm256_unpackhi_ps(c[2], c[3]);
            let t4 = _mm256_unpacklo_ps(c[4], c[5]);
            let t5 = _mm256_unpackhi_ps(c[4], c[5]);
            let t6 = _mm256_unpacklo_ps(c[6], c[7]);
            let t7 = _mm256_unpackhi_ps(c[6], c[7]);
            // u_k: four features of lanes k and k + 4.
            let u0 = _mm256_shuffle_ps::<0x44>(t0, t2);
            let u1 = _mm256_shuffle_ps::<0xEE>(t0, t2);
            let u2 = _mm256_shuffle_ps::<0x44>(t1, t3);
            let u3 = _mm256_shuffle_ps::<0xEE>(t1, t3);
            let u4 = _mm256_shuffle_ps::<0x44>(t4, t6);
            let u5 = _mm256_shuffle_ps::<0xEE>(t4, t6);
            let u6 = _mm256_shuffle_ps::<0x44>(t5, t7);
            let u7 = _mm256_shuffle_ps::<0xEE>(t5, t7);
            let rows = [
                _mm256_permute2f128_ps::<0x20>(u0, u4),
                _mm256_permute2f128_ps::<0x20>(u1, u5),
                _mm256_permute2f128_ps::<0x20>(u2, u6),
                _mm256_permute2f128_ps::<0x20>(u3, u7),
                _mm256_permute2f128_ps::<0x31>(u0, u4),
                _mm256_permute2f128_ps::<0x31>(u1, u5),
                _mm256_permute2f128_ps::<0x31>(u2, u6),
                _mm256_permute2f128_ps::<0x31>(u3, u7),
            ];
            for l in 0..LANES {
                _mm256_storeu_ps(out.as_mut_ptr().add(l * FEATURES + f), rows[l]);
            }
        }
        f += 8;
    }
}

/// Distance response of the features, `math::horizon_response` on eight lanes.
#[inline(always)]
fn horizon_response8(d: F8, inv_h: f32) -> F8 {
    let zero = F8::splat(0.0);
    let m = (1.0 - d.abs() * inv_h).max(zero);
    d.lt(zero).select(-m, d.gt(zero).select(m, F8::splat(1.0)))
}

/// The `Predicate::FEATURE_BLOCK` bits of `mask` as 0/1 columns.
#[inline(always)]
fn predicate_columns(mask: &[u32; LANES]) -> [F8; features::PREDICATES] {
    const { assert!(features::PREDICATES == 8) };
    let b = P::FEATURE_BLOCK;
    [
        predicate_column(mask, b[0]),
        predicate_column(mask, b[1]),
        predicate_column(mask, b[2]),
        predicate_column(mask, b[3]),
        predicate_column(mask, b[4]),
        predicate_column(mask, b[5]),
        predicate_column(mask, b[6]),
        predicate_column(mask, b[7]),
    ]
}

#[inline(always)]
fn predicate_column(mask: &[u32; LANES], p: P) -> F8 {
    M8::has_bit(mask, p.bit()).select(F8::splat(1.0), F8::splat(0.0))
}

/// Per neighbour role, the slot selected (-1 for none) and its fields (slot 0's where there
/// is none, but no predicate bits).
struct Selection {
    best: [I8; 6],
    cx: [F8; 6],
    cy: [F8; 6],
    v: [F8; 6],
    acc: [F8; 6],
    mask: [[u32; LANES]; 6],
    stop_tick: [I8; 6],
    cleared: [M8; 6],
}

/// One role's feature block (all zeros where no neighbour is present). A function, not a
/// closure: a closure in the step is compiled without the step's AVX2 when it is not inlined.
#[inline(always)]
fn neighbour_block(
    p: &Params,
    n: &Selection,
    role: usize,
    ex: F8,
    ey: F8,
    tick: I8,
    a_scale: f32,
) -> [F8; features::NEIGHBOUR] {
    let splat = F8::splat;
    let zero = splat(0.0);
    let inv_h = 1.0 / p.horizon;
    let present = !n.best[role].lt(I8::splat(0));
    let m = &n.mask[role];
    let waiting = M8::has_bit(m, P::HasStoppedInStopRegion.bit()).and_not(n.cleared[role]);
    let waited = (tick - n.stop_tick[role]).to_f32() * p.dt / p.waited_scale;
    let kinematics = [
        horizon_response8(ex - n.cx[role], inv_h),
        horizon_response8(ey - n.cy[role], inv_h),
        n.v[role] / p.v_max,
        n.acc[role] / a_scale,
        waiting.select(waited.min(splat(1.0)), zero),
    ];
    // Selected in registers, then stored: a select into memory can become a masked store,
    // which is slow (microcoded) on AMD. The predicate columns need no select: an absent
    // neighbour's mask has no bits. (Selecting in place over `iter_mut` compiled to 1.3 more
    // instructions a step.)
    let mut selected = kinematics;
    for (o, x) in selected.iter_mut().zip(kinematics) {
        *o = present.select(x, zero);
    }
    let kinematics = selected;
    let b = predicate_columns(m);
    [
        kinematics[0],
        kinematics[1],
        kinematics[2],
        kinematics[3],
        kinematics[4],
        b[0],
        b[1],
        b[2],
        b[3],
        b[4],
        b[5],
        b[6],
        b[7],
    ]
}

/// The feature columns in `features`' layout, each block built whole (so nothing is zeroed
/// first), read by the transposers as one `[F8; FEATURES]`.
#[repr(C)]
struct Columns {
    ego: [F8; features::EGO],
    predicates: [F8; features::PREDICATES],
    neighbours: [[F8; features::NEIGHBOUR]; features::NEIGHBOURS.len()],
}

impl Columns {
    #[inline(always)]
    fn as_array(&self) -> &[F8; FEATURES] {
        const {
            // `features`' layout: the blocks where `neighbour_offset` puts them.
            assert!(features::neighbour_offset(0) == features::EGO + features::PREDICATES);
            assert!(std::mem::size_of::<Columns>() == std::mem::size_of::<[F8; FEATURES]>());
            assert!(std::mem::align_of::<Columns>() == std::mem::align_of::<[F8; FEATURES]>());
        };
        // SAFETY: `Columns` is `repr(C)` and made of `F8` arrays only, so it has no padding
        // and is laid out as `FEATURES` consecutive `F8`s (size and alignment checked above),
        // every one of them initialised.
        unsafe { &*(self as *const Columns).cast::<[F8; FEATURES]>() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The AVX transposer and the portable one write the same bits, and those of the scalar
    /// `clamp`, for the values a clamp can treat differently: NaNs, signed zeros,
    /// infinities, the bounds and their neighbours.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx_rows_equal_portable_rows_bit_for_bit() {
        if !std::arch::is_x86_feature_detected!("avx") {
            return;
        }
        let special = [
            f32::NAN,
            -f32::NAN,
            0.0,
            -0.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            1.0,
            -1.0,
            1.0 + f32::EPSILON,
            -1.0 - f32::EPSILON,
            1.0 - f32::EPSILON / 2.0,
            0.37,
            -2.5,
            f32::MIN_POSITIVE,
            -f32::MIN_POSITIVE / 4.0,
        ];
        let mut col = [F8::splat(0.0); FEATURES];
        for (f, c) in col.iter_mut().enumerate() {
            for l in 0..LANES {
                c.0[l] = special[(f * 7 + l * 3) % special.len()];
            }
        }
        let (mut a, mut b) = (vec![0.0f32; LANES * FEATURES], vec![0.0f32; LANES * FEATURES]);
        clamped_rows(&col, &mut a);
        // SAFETY: the CPU has AVX (checked above).
        unsafe { clamped_rows_avx(&col, &mut b) };
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b));
        for l in 0..LANES {
            for f in 0..FEATURES {
                let want = clamp(col[f].0[l], -1.0, 1.0);
                assert_eq!(
                    a[l * FEATURES + f].to_bits(),
                    want.to_bits(),
                    "lane {l} feature {f}"
                );
            }
        }
    }
}
