//! The controls of a tick: the ego's (given or the manual policy) and the traffic's, the
//! aggressive rule-following manual policy (IDM car following, stopping and waiting at the
//! all-way stop, lane keeping).

use super::*;

impl Chunk {
    /// Controls for every slot: `(acc, steer_rate)`, already clamped to the bounds.
    #[inline(always)]
    pub(super) fn controls(&self, p: &Params, ego: EgoControl, slots: &Slots) -> ([F8; SLOTS], [F8; SLOTS]) {
        let mut acc = [F8::splat(0.0); SLOTS];
        let mut steer = [F8::splat(0.0); SLOTS];
        let first = if matches!(ego, EgoControl::Given(_)) { 1 } else { 0 };
        let occ = &slots.occ;
        let (gap, v_lead) = self.leaders(p, slots);
        for k in first..SLOTS {
            if !occ[k] {
                continue; // never applied: `integrate` skips the slot
            }
            let (a, s) = self.manual_policy(p, k, gap[k], v_lead[k]);
            // Parked vehicles never move. (Selected before the store: a select into memory can
            // become a masked store, which is slow (microcoded) on AMD.)
            let parked = M8::eq_u8(&self.kind[k], Kind::Parked as u8);
            let parked = if k == 0 { M8::FALSE } else { parked };
            acc[k] = parked.select(F8::splat(0.0), a);
            steer[k] = parked.select(F8::splat(0.0), s);
        }
        if let EgoControl::Given(u) = ego {
            lanes(|l| {
                // A NaN control (a broken policy) would poison the world: treat it as zero.
                let [a, psi_dot] = u[l].map(|x| if x.is_nan() { 0.0 } else { x });
                acc[0].0[l] = clamp(a, p.accel_min, p.accel_max);
                steer[0].0[l] = clamp(psi_dot, -p.psi_dot_max, p.psi_dot_max);
            });
        }
        (acc, steer)
    }

    /// Every slot's nearest leader: same road (so the same road frame), ahead, laterally
    /// overlapping; the bumper-to-bumper gap (infinite for none) and the leader's speed. Each
    /// pair of slots is looked at once, for both of them: `j` is `i`'s candidate where
    /// `ds = along[j] - along[i] > 0` and `i` is `j`'s where `-ds > 0` (exactly
    /// `along[i] - along[j]` but for the sign of a zero, which neither test nor gap sees). Each
    /// slot still meets its candidates in ascending slot order, so the first of equal gaps
    /// wins as when every slot scanned all others (half the pair work of that scan).
    #[inline(always)]
    fn leaders(&self, p: &Params, slots: &Slots) -> ([F8; SLOTS], [F8; SLOTS]) {
        let zero = F8::splat(0.0);
        let band = F8::splat(p.follow_band);
        let mut gap = [F8::splat(f32::INFINITY); SLOTS];
        let mut v_lead = [zero; SLOTS];
        let (occ, alive) = (&slots.occ, &slots.alive);
        // The roads widened to 32 bits once: compared as bytes, their masks were narrowed to
        // 16 bits and widened again for every pair.
        let mut road = [I8::splat(0); SLOTS];
        for k in 0..SLOTS {
            road[k] = I8::from_u8(&self.road[k]);
        }
        for i in 0..SLOTS {
            if !occ[i] {
                continue;
            }
            let (s_i, lat_i) = (F8(self.along[i]), F8(self.lat[i]));
            for j in i + 1..SLOTS {
                if !occ[j] {
                    continue;
                }
                let same = road[j].eq(road[i]);
                let beside = same & (F8(self.lat[j]) - lat_i).abs().lt(band);
                if !(beside & (alive[i] | alive[j])).any() {
                    continue; // a candidate of neither in any lane
                }
                let ds = F8(self.along[j]) - s_i;
                let g = ds - p.length;
                let j_leads = alive[j] & beside & ds.gt(zero) & g.lt(gap[i]);
                gap[i] = j_leads.select(g, gap[i]);
                v_lead[i] = j_leads.select(F8(self.v[j]), v_lead[i]);
                let back = -ds;
                let g = back - p.length;
                let i_leads = alive[i] & beside & back.gt(zero) & g.lt(gap[j]);
                gap[j] = i_leads.select(g, gap[j]);
                v_lead[j] = i_leads.select(F8(self.v[i]), v_lead[j]);
            }
        }
        (gap, v_lead)
    }

    /// The aggressive rule-following policy for slot `i` (SPEC section 3), behind its leader
    /// (`leaders`: `gap` infinite for none, `v_lead` its speed): IDM towards the leader and a
    /// virtual stopped leader at the stop point until it may go; lane keeping towards its
    /// lane's centre. Every branch of the law is computed and the lane's case selected, so the
    /// eight worlds run in SIMD lanes.
    #[inline(always)]
    pub(crate) fn manual_policy(&self, p: &Params, i: usize, gap: F8, v_lead: F8) -> (F8, F8) {
        let lay = &p.layout;
        let splat = F8::splat;
        let inf = splat(f32::INFINITY);
        let zero = splat(0.0);
        let s_i = F8(self.along[i]);
        let lat_i = F8(self.lat[i]);
        let sqrt_ab2 = 2.0 * (p.idm_a * p.idm_b).sqrt();
        let v = F8(self.v[i]);
        let cross = !M8::eq_u8(&self.road[i], 0);
        let per_road = |main: f32, cross_road: f32| cross.select(splat(cross_road), splat(main));
        let vr = v / p.speed_limit;
        let free = 1.0 - (vr * vr) * (vr * vr);
        // Leader term.
        let has_leader = gap.lt(inf);
        let dv = v - v_lead;
        let s_star = p.min_gap + (v * p.time_headway + v * dv / sqrt_ab2).max(zero);
        let g = gap.max(splat(0.05));
        let lead = has_leader.select((s_star / g) * (s_star / g), zero);
        // IDM alone brakes late and hard when closing fast (its braking can exceed the
        // brake bound and then undershoot the gap); cap it with the constant deceleration
        // that closes the speed difference exactly at the minimum gap, once that needs at
        // least the comfortable deceleration.
        let closing = (v - v_lead).max(zero);
        let need_lead = closing * closing / (2.0 * (gap - p.min_gap).max(splat(1e-3)));
        let safe = (has_leader & need_lead.ge(splat(p.idm_b))).select(-need_lead, inf);
        // The stop point, until released or past the box: brake on the constant
        // deceleration profile that ends exactly there once it needs at least the
        // comfortable deceleration; hold with the brake when at (or past) the point.
        let holding = !(M8::from_flags(&self.released[i]) | M8::from_flags(&self.cleared[i]));
        let d = per_road(lay.stop_point[0], lay.stop_point[1]) - s_i;
        let need = v * v / (2.0 * d.max(splat(1e-3)));
        let comfortable = need.ge(splat(p.idm_b));
        let hold = d.le(zero) | (d.le(splat(STOP_HOLD_DISTANCE)) & !comfortable);
        let stop = holding.select(
            hold.select(splat(-p.max_brake), comfortable.select(-need, inf)),
            inf,
        );
        let a = (p.idm_a * (free - lead)).min(stop).min(safe);
        let acc = clamp8(clamp8(a, -p.max_brake, p.idm_a), p.accel_min, p.accel_max);
        // Lane keeping.
        let surface_lo = per_road(lay.surface_lat[0][0], lay.surface_lat[1][0]);
        let lane_lat = surface_lo + (F8::from_u8(&self.lane[i]) + 0.5) * lay.lane_width;
        let e_lat = lat_i - lane_lat;
        let road_dir = per_road(0.0, std::f32::consts::FRAC_PI_2);
        let e_th = wrap_angle8(F8(self.theta[i]) - road_dir);
        let psi_des = clamp8(
            -(p.lateral_gain * e_lat + p.heading_gain * e_th),
            -p.psi_max,
            p.psi_max,
        );
        let steer = clamp8(
            p.steer_gain * (psi_des - F8(self.psi[i])),
            -p.psi_dot_max,
            p.psi_dot_max,
        );
        (acc, steer)
    }
}
