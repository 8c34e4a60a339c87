//! Labelling after a move: the predicates of every vehicle (stop regions, the box, priority
//! at the all-way stop, lanes), the reference speed and the ego's lane predicates.

use super::*;

impl Chunk {
    /// The labelling function for every vehicle (SPEC section 4). Idempotent on an unchanged
    /// state, so re-running it after a reset leaves other lanes as they were.
    pub(super) fn label(&mut self, p: &Params, active: M8) {
        let slots = self.slots();
        self.label_slots(p, active, &slots);
    }

    /// `label` with `slots` read by the caller (labelling kills and spawns nobody).
    #[inline(always)]
    pub(super) fn label_slots(&mut self, p: &Params, active: M8, slots: &Slots) {
        let lay = &p.layout;
        let splat = F8::splat;
        let (alive, occ) = (slots.alive, slots.occ);
        let mut in_box = [M8::FALSE; SLOTS];
        let mut n_box = I8::splat(0);
        for k in 0..SLOTS {
            if !occ[k] {
                continue;
            }
            let b = alive[k]
                & obb_overlaps_aabb8(
                    F8(self.cx[k]),
                    F8(self.cy[k]),
                    F8(self.cos[k]),
                    F8(self.sin[k]),
                    lay.half_length,
                    lay.half_width,
                    lay.box_x,
                    lay.box_y,
                );
            in_box[k] = b;
            n_box = n_box - b.to_i8();
        }
        // Region predicates, stop bookkeeping, box entry and exit.
        const STICKY: u32 = P::HasEnteredStopRegion.bit() | P::HasStoppedInStopRegion.bit();
        let tick = I8(std::array::from_fn(|l| self.tick[l] as i32));
        for k in 0..SLOTS {
            if !occ[k] {
                // What the code below computes for dead vehicles: no bits, the rest frozen.
                self.mask[k] = [0; LANES];
                continue;
            }
            let cross = !M8::eq_u8(&self.road[k], 0);
            let per_road = |main: f32, cross_road: f32| cross.select(splat(cross_road), splat(main));
            let (along, lat) = (F8(self.along[k]), F8(self.lat[k]));
            let v = F8(self.v[k]);
            let on_surface = lat.ge(per_road(lay.surface_lat[0][0], lay.surface_lat[1][0]))
                & lat.le(per_road(lay.surface_lat[0][1], lay.surface_lat[1][1]));
            let in_stop = on_surface
                & along.ge(per_road(lay.stop_region[0][0], lay.stop_region[1][0]))
                & along.le(per_road(lay.stop_region[0][1], lay.stop_region[1][1]));
            let forward = cross.select(F8(self.sin[k]), F8(self.cos[k])).gt(splat(0.0));
            let start = per_road(lay.section[0][0], lay.section[1][0]);
            let on_route = on_surface & forward & along.ge(start - lay.half_length);
            let old = self.mask[k];
            let had_stopped = M8::has_bit(&old, P::HasStoppedInStopRegion.bit());
            let stops_now = in_stop & v.le(splat(p.stop_speed)) & active & alive[k];
            self.stop_tick[k] = stops_now
                .and_not(had_stopped)
                .select_i(tick, I8(self.stop_tick[k]))
                .0;
            let inside = in_box[k];
            let entered = M8::from_flags(&self.entered_box[k]) | inside;
            self.entered_box[k] = entered.to_flags();
            let leaves = alive[k] & entered.and_not(inside);
            self.cleared[k] = (M8::from_flags(&self.cleared[k]) | leaves).to_flags();
            // Clear of others: the only box occupant, if any, is this vehicle.
            let clear = (n_box + inside.to_i8()).eq_zero();
            let bits = [
                (in_stop, P::InStopRegion),
                (!in_stop, P::NotInStopRegion),
                (in_stop, P::HasEnteredStopRegion),
                (stops_now, P::HasStoppedInStopRegion),
                (inside, P::InIntersection),
                (v.gt(splat(p.speed_limit)), P::OverSpeedLimit),
                (on_route, P::OnRoute),
                (clear, P::IntersectionIsClear),
            ];
            let mut m: [u32; LANES] = std::array::from_fn(|l| old[l] & STICKY);
            for (holds, pred) in bits {
                let b = holds.bit(pred.bit());
                m = std::array::from_fn(|l| m[l] | b[l]);
            }
            self.mask[k] = alive[k].select_u(m, [0; LANES]);
        }
        self.label_priority(&alive);
        self.label_ego_lanes8(p);
        self.label_v_ref(p, slots);
    }

    /// The ego's reference speed (SPEC 7): the speed limit, lowered by the reference curve
    /// min(v_limit, sqrt(2 b d)) towards the next point where the rules make it stop:
    /// - the stop point, until it has priority and the box is clear (`released`) or it has
    ///   crossed; 0 once it has stopped there, so a legal wait for its turn costs nothing;
    /// - the minimum gap behind the nearest stopped vehicle ahead in its current lane
    ///   (0 while it stays behind it; a lane change away restores the limit).
    ///
    /// Reads only labelled state (centres, lanes, speeds, stop bits, release), so it is
    /// idempotent like the rest of `label`.
    #[inline(always)]
    pub(super) fn label_v_ref(&mut self, p: &Params, slots: &Slots) {
        let (alive, occ) = (&slots.alive, &slots.occ);
        let splat = F8::splat;
        let zero = splat(0.0);
        let lay = &p.layout;
        let ex = F8(self.cx[0]);
        let curve = |d: F8| (2.0 * p.idm_b * d.max(zero)).sqrt().min(splat(p.speed_limit));
        let holding = !(M8::from_flags(&self.released[0]) | M8::from_flags(&self.cleared[0]));
        let stopped = M8::has_bit(&self.mask[0], P::HasStoppedInStopRegion.bit());
        let to_stop = splat(lay.stop_point[0]) - ex;
        let at_stop = stopped.select(zero, curve(to_stop));
        let mut v_ref = holding.select(at_stop, splat(p.speed_limit));
        for j in (1..SLOTS).filter(|&j| occ[j]) {
            let ahead = F8(self.cx[j]) - ex;
            let parked = alive[j]
                & M8::eq_u8(&self.road[j], 0)
                & M8::eq_u8s(&self.lane[j], &self.lane[0])
                & F8(self.v[j]).le(splat(p.stop_speed))
                & ahead.gt(zero);
            if !parked.any() {
                continue; // what the select below gives: no lane has a stopped car ahead here
            }
            let behind_it = curve(ahead - p.length - p.min_gap);
            v_ref = parked.select(v_ref.min(behind_it), v_ref);
        }
        self.v_ref = v_ref.0;
    }

    /// First come, first served: the earliest stop (ties: lower slot) among the vehicles
    /// still waiting or crossing has priority; with the box clear that releases it.
    #[inline(always)]
    pub(super) fn label_priority(&mut self, alive: &[M8; SLOTS]) {
        // A loop, not `std::array::from_fn`: its closure over `self` stayed a call, compiled
        // without the step's AVX2 (eight calls a tick, each with a `vzeroupper`).
        let mut waiting = [M8::FALSE; SLOTS];
        for k in 0..SLOTS {
            waiting[k] = (alive[k] & M8::has_bit(&self.mask[k], P::HasStoppedInStopRegion.bit()))
                .and_not(M8::from_flags(&self.cleared[k]));
        }
        if !waiting.iter().fold(M8::FALSE, |a, &w| a | w).any() {
            return; // nobody waits in this chunk (the common case): no bit to set
        }
        // The earliest stop wins, a lower slot on ties: per lane, the first slot in slot order
        // whose stop tick is below every earlier waiting slot's (one pass, instead of testing
        // every pair; the same winner).
        let waits: [bool; SLOTS] = std::array::from_fn(|k| waiting[k].any());
        let mut found = M8::FALSE;
        let mut best_tick = I8::splat(0);
        let mut best_slot = I8::splat(-1);
        for k in (0..SLOTS).filter(|&k| waits[k]) {
            let stop_tick = I8(self.stop_tick[k]);
            let better = waiting[k] & (!found | stop_tick.lt(best_tick));
            best_tick = better.select_i(stop_tick, best_tick);
            best_slot = better.select_i(I8::splat(k as i32), best_slot);
            found = found | waiting[k];
        }
        for i in (0..SLOTS).filter(|&i| waits[i]) {
            let first = waiting[i] & best_slot.plus(-(i as i32)).eq_zero();
            let mask = first.bit(P::HigherPriority.bit());
            self.mask[i] = std::array::from_fn(|l| self.mask[i][l] | mask[l]);
            let release = first & M8::has_bit(&self.mask[i], P::IntersectionIsClear.bit());
            self.released[i] = (M8::from_flags(&self.released[i]) | release).to_flags();
        }
    }

    /// `label_ego_lanes` for the eight lanes at once: the same operations in the same order,
    /// so each lane gets the scalar function's bits (tested).
    #[inline(always)]
    pub(super) fn label_ego_lanes8(&mut self, p: &Params) {
        let lay = &p.layout;
        let alive = M8::from_flags(&self.alive[0]);
        let lat = F8(self.cy[0]);
        let ref_lane = F8::from_u8(&self.ref_lane);
        let surface = lay.surface_lat[0][0];
        let reference = surface + (ref_lane + 0.5) * lay.lane_width;
        let other = surface + ((1.0 - ref_lane.min(F8::splat(1.0))) + 0.5) * lay.lane_width;
        let half_lane = F8::splat(0.5 * lay.lane_width);
        let extent = lay.half_length * F8(self.sin[0]).abs() + lay.half_width * F8(self.cos[0]).abs();
        let initial = (lat - reference).abs().le(half_lane).bit(P::InInitialLane.bit());
        let target = ((lat - other).abs() + extent)
            .le(half_lane)
            .bit(P::InTargetLane.bit());
        let keep = !(P::InInitialLane.bit() | P::InTargetLane.bit());
        let nearest = lat.ge(F8::splat(surface + lay.lane_width));
        for l in 0..LANES {
            let m = self.mask[0][l] & keep;
            if alive.0[l] != 0 {
                self.mask[0][l] = m | initial[l] | target[l];
                self.lane[0][l] = u8::from(nearest.0[l] != 0);
            } else {
                self.mask[0][l] = m;
            }
        }
    }

    /// The ego's option-specific lane predicates (`in_initial_lane`, `in_target_lane`).
    #[inline(always)]
    pub(crate) fn label_ego_lanes(&mut self, p: &Params, l: usize) {
        let lay = &p.layout;
        let m = self.mask[0][l] & !(P::InInitialLane.bit() | P::InTargetLane.bit());
        if !self.alive[0][l].get() {
            self.mask[0][l] = m;
            return;
        }
        let lat = self.cy[0][l];
        let reference = lay.lane_centre_lat(crate::layout::Road::Main, self.ref_lane[l]);
        let other = lay.lane_centre_lat(crate::layout::Road::Main, 1 - self.ref_lane[l].min(1));
        let half_lane = 0.5 * lay.lane_width;
        let extent = lay.half_length * self.sin[0][l].abs() + lay.half_width * self.cos[0][l].abs();
        let mut bits = m;
        if (lat - reference).abs() <= half_lane {
            bits |= P::InInitialLane.bit();
        }
        if (lat - other).abs() + extent <= half_lane {
            bits |= P::InTargetLane.bit();
        }
        self.mask[0][l] = bits;
        self.lane[0][l] = lay.nearest_lane(crate::layout::Road::Main, lat);
    }
}
