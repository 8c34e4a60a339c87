//! The ego's outcome of a tick: collisions, the LTL monitors' steps, leaving the road or the
//! section, the time limit, and the reward terms.

use super::*;

impl Chunk {
    /// Collision, off-road, goal and timeout checks, reward and monitors for the ego.
    #[inline(always)]
    pub(super) fn ego_outcome(
        &mut self,
        ctx: &StepCtx,
        active: &[bool; LANES],
        prev_acc: &[f32; LANES],
        prev_steer: &[f32; LANES],
        slots: &Slots,
    ) {
        let p = ctx.p;
        let lay = &p.layout;
        // Collisions of the ego with any other vehicle (broad phase on centre distance; the
        // exact test only where some lane is near, which is rare).
        let mut hit = M8::FALSE;
        let reach2 = (2.0 * lay.half_length).powi(2) + (2.0 * lay.half_width).powi(2);
        let (ex, ey, ec, es) = (F8(self.cx[0]), F8(self.cy[0]), F8(self.cos[0]), F8(self.sin[0]));
        for j in (1..SLOTS).filter(|&j| slots.occ[j]) {
            let (jx, jy) = (F8(self.cx[j]), F8(self.cy[j]));
            let (dx, dy) = (jx - ex, jy - ey);
            let near = slots.alive[j] & (dx * dx + dy * dy).le(F8::splat(reach2));
            if near.any() {
                let (jc, js) = (F8(self.cos[j]), F8(self.sin[j]));
                hit = hit
                    | (near & obb_overlap8(ex, ey, ec, es, jx, jy, jc, js, lay.half_length, lay.half_width));
            }
        }
        let hit = hit.to_bools();
        // The reward terms of the eight lanes at once: the scalar formulas' operations in
        // their order, so each lane has the bits of the scalar computation.
        let w = &p.weights;
        let (lat, v, v_ref) = (F8(self.cy[0]), F8(self.v[0]), F8(self.v_ref));
        let (a, sr) = (F8(self.acc[0]), F8(self.steer_rate[0]));
        // The centre of the ego's nearest lane (`label_ego_lanes` has just set `lane[0]` to it).
        let nearest = lay.surface_lat[0][0] + (F8::from_u8(&self.lane[0]) + 0.5) * lay.lane_width;
        let terms: [F8; N_TERMS] = [
            lat - nearest,
            wrap_angle8(F8(self.theta[0])),
            v - v_ref,
            (v_ref - v).min(F8::splat(0.0)),
            a,
            (a - F8(*prev_acc)) / p.dt,
            sr,
            (sr - F8(*prev_steer)) / p.dt,
            v * v * F8(self.tan_psi[0]) / p.wheelbase,
        ];
        let mut reward = F8::splat(0.0);
        for t in 0..N_TERMS {
            reward = reward - w[t] * terms[t] * terms[t];
        }
        for l in 0..LANES {
            if !active[l] {
                continue;
            }
            let mask = self.mask[0][l];
            // Monitors: global rules, then the running option's formula.
            let mut violated = false;
            for (m, table) in ctx.rules.global.iter().enumerate() {
                let s = table.step(self.monitors[l][m], mask);
                self.monitors[l][m] = s;
                violated |= table.is_reject(s);
            }
            self.option_ticks[l] += 1;
            if let Some(table) = ctx.rules.options.get(self.option_formula[l] as usize) {
                let s = table.step(self.monitors[l][MAX_MONITORS - 1], mask);
                self.monitors[l][MAX_MONITORS - 1] = s;
                violated |= table.is_reject(s);
            }
            let x = self.cx[0][l];
            let lat = self.cy[0][l];
            let stopped = P::HasStoppedInStopRegion.holds(mask);
            self.terms[l] = std::array::from_fn(|t| terms[t].0[l]);
            let mut r = reward.0[l];
            // Goal bonus for the first stop in the stop region.
            let first_stop = stopped && self.stop_tick[0][l] == self.tick[l] as i32;
            if first_stop {
                r += p.stop_bonus;
            }
            // Termination, most severe first.
            let off_road = lat < lay.surface_lat[0][0]
                || lat > lay.surface_lat[0][1]
                || x < lay.section[0][0] - lay.half_length;
            let reason = if hit[l] {
                r += p.collision_penalty;
                Reason::Collision
            } else if violated {
                r += p.violation_penalty;
                Reason::Violation
            } else if off_road {
                r += p.off_road_penalty;
                Reason::OffRoad
            } else if x > lay.section[0][1] {
                r += p.exit_bonus;
                Reason::Goal
            } else if self.tick[l] >= p.max_ticks {
                Reason::Timeout
            } else {
                Reason::Running
            };
            self.reward[l] = r;
            self.episode_return[l] += r;
            if reason != Reason::Running {
                self.done[l] = true;
                self.reason[l] = reason as u8;
            }
        }
    }
}
