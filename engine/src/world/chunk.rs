//! One chunk of `LANES` worlds in struct-of-arrays form, and the world step over it.
//!
//! Layout: every per-vehicle field is `[[T; LANES]; SLOTS]` (slot-major, so the loops over a
//! slot's lanes vectorise: one 8-wide SIMD lane per world), every per-world field is
//! `[T; LANES]`. A chunk is a plain value (no heap), a few KiB, so a worker keeps it in L1
//! while it steps. Worlds never interact, so chunks are stepped independently and the
//! result cannot depend on the thread count or on which chunk a world sits in.
//!
//! The step, in order (`Chunk::step`):
//! 1. pending resets (next-step auto-reset),
//! 2. controls: ego from the caller or the manual policy, traffic from the IDM policy,
//! 3. explicit Euler integration of the bicycle model on the pre-step state,
//! 4. derived kinematics (centres, road frames) and removal of actors past their section,
//! 5. the labelling function (predicates, stop order, priority),
//! 6. the ego's outcome: collision, off-road, goal, timeout, reward, LTL monitors,
//! 7. features, then same-step auto-reset.

use crate::dynamics::{Pose8, euler_step8};
use crate::features::{self, FEATURES};
use crate::layout::Layout;
use crate::math::simd::{F8, I8, M8};
use crate::math::{clamp, clamp8, sin_cos, sin_cos8, tan, tan8, wrap_angle, wrap_angle8};
use crate::predicates::Predicate as P;
use crate::rng::Rng;
use crate::scenario::{Generator, Kind, WorldSpec};
use crate::world::rules::{MAX_MONITORS, NO_FORMULA, Rules};
use crate::world::{AutoReset, Params, Reason, StepOut};
use crate::{LANES, SLOTS};

/// Reward terms recorded per world and step, in this order (each before weighting).
pub const REWARD_TERMS: [&str; 9] = [
    "e_y",
    "e_theta",
    "v_minus_v_ref",
    "overspeed",
    "a",
    "a_dot",
    "psi_dot",
    "psi_ddot",
    "lateral_accel",
];
pub const N_TERMS: usize = REWARD_TERMS.len();

/// Plain data with a fixed little-endian byte form (`WorldSnapshot::to_bytes`).
trait Plain: Sized {
    fn put(&self, out: &mut Vec<u8>);
    fn get(input: &mut &[u8]) -> Option<Self>;
}

fn take<const N: usize>(input: &mut &[u8]) -> Option<[u8; N]> {
    let (head, rest) = input.split_first_chunk::<N>()?;
    *input = rest;
    Some(*head)
}

macro_rules! plain_number {
    ($($t:ty),*) => {$(
        impl Plain for $t {
            fn put(&self, out: &mut Vec<u8>) {
                out.extend_from_slice(&self.to_le_bytes());
            }
            fn get(input: &mut &[u8]) -> Option<Self> {
                take(input).map(<$t>::from_le_bytes)
            }
        }
    )*};
}
plain_number!(f32, u8, u32, i32, u64);

impl Plain for bool {
    fn put(&self, out: &mut Vec<u8>) {
        out.push(*self as u8);
    }
    fn get(input: &mut &[u8]) -> Option<Self> {
        match take::<1>(input)?[0] {
            0 => Some(false),
            1 => Some(true),
            _ => None,
        }
    }
}

impl<T: Plain + Copy + Default, const N: usize> Plain for [T; N] {
    fn put(&self, out: &mut Vec<u8>) {
        self.iter().for_each(|x| x.put(out));
    }
    fn get(input: &mut &[u8]) -> Option<Self> {
        let mut a = [T::default(); N];
        for x in a.iter_mut() {
            *x = T::get(input)?;
        }
        Some(a)
    }
}

/// Declares the chunk's fields once and derives the chunk, the one-world snapshot and the
/// copies between them, so a new field cannot be forgotten in snapshots.
macro_rules! soa {
    (
        vehicle { $($(#[$vm:meta])* $vf:ident : $vt:ty = $vd:expr,)* }
        world { $($(#[$wm:meta])* $wf:ident : $wt:ty = $wd:expr,)* }
    ) => {
        /// `LANES` worlds; see the module docs for the layout.
        #[derive(Clone, Debug)]
        pub(crate) struct Chunk {
            $($(#[$vm])* pub $vf: [[$vt; LANES]; SLOTS],)*
            $($(#[$wm])* pub $wf: [$wt; LANES],)*
            /// Derived, not part of the state: footprint centres and headings' (cos, sin),
            /// refreshed after every change of pose.
            pub cx: [[f32; LANES]; SLOTS],
            pub cy: [[f32; LANES]; SLOTS],
            pub cos: [[f32; LANES]; SLOTS],
            pub sin: [[f32; LANES]; SLOTS],
            /// Footprint centre in the vehicle's own road frame (see `layout`).
            pub along: [[f32; LANES]; SLOTS],
            pub lat: [[f32; LANES]; SLOTS],
        }

        /// The complete state of one world, copied out of (and back into) a chunk lane:
        /// what the planner forks. Plain data, about 0.7 KiB.
        #[derive(Clone, Debug, PartialEq)]
        pub struct WorldSnapshot {
            $(pub(crate) $vf: [$vt; SLOTS],)*
            $(pub(crate) $wf: $wt,)*
            /// The world's features at the snapshot (a function of the fields above, kept
            /// so a restore copies them instead of computing a whole chunk's again).
            pub(crate) features: [f32; FEATURES],
        }

        impl Chunk {
            pub fn new() -> Chunk {
                Chunk {
                    $($vf: [[$vd; LANES]; SLOTS],)*
                    $($wf: [$wd; LANES],)*
                    cx: [[0.0; LANES]; SLOTS],
                    cy: [[0.0; LANES]; SLOTS],
                    cos: [[1.0; LANES]; SLOTS],
                    sin: [[0.0; LANES]; SLOTS],
                    along: [[0.0; LANES]; SLOTS],
                    lat: [[0.0; LANES]; SLOTS],
                }
            }

            /// Lane `l`'s state; its `features` are the caller's to fill (the chunk does not
            /// hold them).
            pub fn snapshot(&self, l: usize) -> WorldSnapshot {
                WorldSnapshot {
                    $($vf: std::array::from_fn(|k| self.$vf[k][l]),)*
                    $($wf: self.$wf[l],)*
                    features: [0.0; FEATURES],
                }
            }

            pub fn restore(&mut self, l: usize, s: &WorldSnapshot, layout: &Layout) {
                $(for k in 0..SLOTS { self.$vf[k][l] = s.$vf[k]; })*
                $(self.$wf[l] = s.$wf;)*
                self.refresh_lane(l, layout);
            }

            /// Clears lane `l` to an empty world (no vehicles).
            fn clear_lane(&mut self, l: usize) {
                $(for k in 0..SLOTS { self.$vf[k][l] = $vd; })*
                $(self.$wf[l] = $wd;)*
            }
        }

        impl WorldSnapshot {
            /// The snapshot as bytes: every field in declaration order, little-endian, bools
            /// as one byte (what a training checkpoint stores of its worlds).
            pub fn to_bytes(&self, out: &mut Vec<u8>) {
                $(self.$vf.put(out);)*
                $(self.$wf.put(out);)*
                self.features.put(out);
            }

            /// Reads [`WorldSnapshot::to_bytes`]'s bytes; `None` unless they are exactly one
            /// snapshot of this build's layout (a bool byte other than 0 or 1 is rejected).
            pub fn from_bytes(mut bytes: &[u8]) -> Option<WorldSnapshot> {
                let input = &mut bytes;
                let s = WorldSnapshot {
                    $($vf: Plain::get(input)?,)*
                    $($wf: Plain::get(input)?,)*
                    features: Plain::get(input)?,
                };
                input.is_empty().then_some(s)
            }
        }
    };
}

soa! {
    vehicle {
        /// Rear-axle position, m.
        px: f32 = 0.0,
        py: f32 = 0.0,
        /// Heading, rad.
        theta: f32 = 0.0,
        /// Speed, m/s.
        v: f32 = 0.0,
        /// Steering angle, rad.
        psi: f32 = 0.0,
        /// Last applied control: acceleration, m/s^2, and steering rate, rad/s.
        acc: f32 = 0.0,
        steer_rate: f32 = 0.0,
        alive: bool = false,
        /// `Kind` as u8.
        kind: u8 = Kind::Traffic as u8,
        /// `Road` as u8.
        road: u8 = 0,
        /// Lane the vehicle keeps (traffic); for the ego, its nearest lane.
        lane: u8 = 0,
        /// Predicate bits (`predicates::Predicate`) after the last step.
        mask: u32 = 0,
        /// Tick at which it first stopped in its stop region (valid once has_stopped).
        stop_tick: i32 = 0,
        /// May cross: it stopped and then had priority with the box clear; sticky.
        released: bool = false,
        /// Its footprint has overlapped the intersection box.
        entered_box: bool = false,
        /// It has left the intersection behind it (or spawned past it).
        cleared: bool = false,
    }
    world {
        /// Lane holds a world of the batch (false for padding lanes of the last chunk).
        live: bool = false,
        /// Ticks since reset.
        tick: u32 = 0,
        /// The episode has ended; `reason` says how.
        done: bool = false,
        reason: u8 = Reason::Running as u8,
        /// Next-step auto-reset: reset at the start of the next step.
        pending_reset: bool = false,
        /// Undiscounted sum of rewards this episode.
        episode_return: f32 = 0.0,
        /// Reward of the last step.
        reward: f32 = 0.0,
        /// Reward terms of the last step (`REWARD_TERMS`), unweighted.
        terms: [f32; N_TERMS] = [0.0; N_TERMS],
        /// The ego's reference speed after the last labelling, m/s (`Chunk::label_v_ref`):
        /// what the reward, the features and the recordings read.
        v_ref: f32 = 0.0,
        /// The lane the running option started in.
        ref_lane: u8 = 0,
        /// (world index, episode): what the generator was seeded with.
        world_index: u64 = 0,
        episode: u32 = 0,
        /// Monitor states: global rules first, the option formula in the last slot.
        monitors: [u8; MAX_MONITORS] = [0; MAX_MONITORS],
        /// The running option's formula id (`NO_FORMULA` for none).
        option_formula: u8 = NO_FORMULA,
        /// Ticks since the running option started.
        option_ticks: u32 = 0,
    }
}

/// What the ego does this step.
#[derive(Clone, Copy, Debug)]
pub enum EgoControl<'a> {
    /// The same rule-following policy as the traffic.
    Manual,
    /// One (a, psi_dot) per world of this chunk, clamped to the control bounds.
    Given(&'a [[f32; 2]]),
}

/// Everything a chunk step reads besides the chunk.
pub(crate) struct StepCtx<'a> {
    pub p: &'a Params,
    pub rules: &'a Rules,
    pub generator: &'a dyn Generator,
    pub seed: u64,
    pub auto_reset: AutoReset,
}

#[inline(always)]
fn lanes<F: FnMut(usize)>(f: F) {
    (0..LANES).for_each(f)
}

impl Chunk {
    /// Slots that hold a live vehicle in at least one lane. A slot that is dead in all eight
    /// lanes is skipped by every phase of the step: dead vehicles are frozen (no control,
    /// no motion, no label bits), so skipping their slot changes nothing, and with five
    /// cars in eight slots it saves about a quarter of the vehicle work.
    #[inline(always)]
    fn occupied(&self) -> [bool; SLOTS] {
        std::array::from_fn(|k| u64::from_ne_bytes(self.alive[k].map(|a| a as u8)) != 0)
    }

    /// `alive` as lane masks, one per slot.
    #[inline(always)]
    fn alive_masks(&self) -> [M8; SLOTS] {
        std::array::from_fn(|k| M8::from_bools(&self.alive[k]))
    }

    /// Recomputes the derived centre and heading arrays of every slot of lane `l`.
    pub fn refresh_lane(&mut self, l: usize, layout: &Layout) {
        for k in 0..SLOTS {
            self.refresh_vehicle(k, l, layout);
        }
    }

    /// Derived centre, heading and road-frame arrays of one vehicle.
    #[inline(always)]
    fn refresh_vehicle(&mut self, k: usize, l: usize, layout: &Layout) {
        let (s, c) = sin_cos(self.theta[k][l]);
        let cx = self.px[k][l] + layout.centre_offset * c;
        let cy = self.py[k][l] + layout.centre_offset * s;
        let cross = self.road[k][l] != 0;
        self.cos[k][l] = c;
        self.sin[k][l] = s;
        self.cx[k][l] = cx;
        self.cy[k][l] = cy;
        self.along[k][l] = if cross { cy } else { cx };
        self.lat[k][l] = if cross { -cx } else { cy };
    }

    /// Writes a generated world into lane `l` (tick 0), labels it and starts its monitors.
    pub fn load(&mut self, l: usize, spec: &WorldSpec, index: u64, episode: u32, ctx: &StepCtx) {
        let layout = &ctx.p.layout;
        self.clear_lane(l);
        self.live[l] = true;
        self.world_index[l] = index;
        self.episode[l] = episode;
        self.ref_lane[l] = spec.reference_lane;
        let dt = ctx.p.dt;
        for (k, v) in spec.iter() {
            let road = v.road;
            let lat = layout.lane_centre_lat(road, v.lane) + v.lat_offset;
            let (cx, cy) = Layout::to_world(road, v.s, lat);
            let theta = Layout::heading(road) + v.heading_offset;
            let (s, c) = sin_cos(theta);
            self.px[k][l] = cx - layout.centre_offset * c;
            self.py[k][l] = cy - layout.centre_offset * s;
            self.theta[k][l] = theta;
            self.v[k][l] = v.v;
            self.alive[k][l] = true;
            self.kind[k][l] = v.kind as u8;
            self.road[k][l] = road as u8;
            self.lane[k][l] = v.lane;
            if let Some(ago) = v.stopped_for {
                self.mask[k][l] |= P::HasStoppedInStopRegion.bit() | P::HasEnteredStopRegion.bit();
                self.stop_tick[k][l] = -((ago / dt).round() as i32);
            }
            if v.s > layout.box_s[road as usize][1] {
                self.cleared[k][l] = true;
            }
        }
        self.refresh_lane(l, layout);
    }

    /// Generates and loads the world (index, episode) into lane `l`.
    pub fn generate(&mut self, l: usize, index: u64, episode: u32, ctx: &StepCtx, spec: &mut WorldSpec) {
        let mut rng = Rng::for_world(ctx.seed, index, episode);
        ctx.generator.generate(&ctx.p.cfg, &ctx.p.layout, &mut rng, spec);
        self.load(l, spec, index, episode, ctx);
    }

    /// Finishes a reset of the lanes in `fresh`: labels, starts the monitors on the first
    /// letter, and marks them running.
    pub fn start_episodes(&mut self, fresh: [bool; LANES], ctx: &StepCtx) {
        self.label(ctx.p, M8::from_bools(&fresh));
        lanes(|l| {
            if fresh[l] {
                let mask = self.mask[0][l];
                for (m, table) in ctx.rules.global.iter().enumerate() {
                    self.monitors[l][m] = table.step(table.initial(), mask);
                }
                self.label_ego_lanes(ctx.p, l);
            }
        });
    }

    /// One step of every live lane; see the module docs for the order.
    ///
    /// Runtime CPU dispatch: the default build targets baseline x86-64 (SSE2, 4-wide), where
    /// each 8-lane operation takes two instructions; on a CPU with AVX2 the same code,
    /// compiled a second time for AVX2 + FMA, takes one. Every callee of `step_impl` is
    /// `#[inline(always)]` so that it is compiled into (and for) each copy. The copies give
    /// bitwise-identical results (see `simd` and the test `dispatched_step_equals_portable_step`).
    pub fn step(&mut self, ego: EgoControl, ctx: &StepCtx, out: &mut StepOut, spec: &mut WorldSpec) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has the features `step_avx2` is compiled for.
            return unsafe { self.step_avx2(ego, ctx, out, spec) };
        }
        self.step_impl(ego, ctx, out, spec)
    }

    /// `step_impl` compiled for AVX2 + FMA (no FMA is emitted: Rust never contracts `a * b + c`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn step_avx2(&mut self, ego: EgoControl, ctx: &StepCtx, out: &mut StepOut, spec: &mut WorldSpec) {
        self.step_impl(ego, ctx, out, spec)
    }

    /// The step itself, for whichever target the caller is compiled for.
    #[inline(always)]
    fn step_impl(&mut self, ego: EgoControl, ctx: &StepCtx, out: &mut StepOut, spec: &mut WorldSpec) {
        let p = ctx.p;
        // 1. Next-step auto-reset: the step that follows a terminal step only resets.
        let mut fresh = [false; LANES];
        for l in 0..LANES {
            if self.live[l] && self.pending_reset[l] {
                let (index, episode) = (self.world_index[l], self.episode[l].wrapping_add(1));
                self.generate(l, index, episode, ctx, spec);
                fresh[l] = true;
            }
        }
        if fresh.iter().any(|&f| f) {
            self.start_episodes(fresh, ctx);
        }
        let mut active = [false; LANES];
        lanes(|l| active[l] = self.live[l] && !self.done[l] && !fresh[l]);
        let act = M8::from_bools(&active);

        // 2. Controls.
        let (acc, steer) = self.controls(p, ego);
        // 3. Dynamics.
        let prev_acc = self.acc[0];
        let prev_steer = self.steer_rate[0];
        self.integrate(p, &acc, &steer, act);
        // 4. Derived kinematics and removal of actors that left their section.
        self.refresh_and_remove(p, act);
        lanes(|l| self.tick[l] += active[l] as u32);
        // 5. Labels.
        self.label(p, act);
        // 6. The ego's outcome.
        self.ego_outcome(ctx, &active, &prev_acc, &prev_steer);
        // 7. Features, outputs, same-step auto-reset.
        self.write_features(p, out.features);
        for l in 0..LANES {
            if !self.live[l] {
                continue;
            }
            let reason = Reason::from_u8(self.reason[l]);
            out.reward[l] = if active[l] { self.reward[l] } else { 0.0 };
            out.terminated[l] = active[l] && self.done[l] && reason != Reason::Timeout;
            out.truncated[l] = active[l] && reason == Reason::Timeout;
            out.reason[l] = if active[l] { reason } else { Reason::Running };
            out.episode_return[l] = self.episode_return[l];
            out.ticks[l] = self.tick[l];
            if active[l] && self.done[l] {
                match ctx.auto_reset {
                    AutoReset::Disabled => {}
                    AutoReset::NextStep => self.pending_reset[l] = true,
                    AutoReset::SameStep => {}
                }
            }
        }
        if ctx.auto_reset == AutoReset::SameStep {
            let mut reset = [false; LANES];
            lanes(|l| reset[l] = active[l] && self.done[l]);
            if reset.iter().any(|&r| r) {
                for l in 0..LANES {
                    if reset[l] {
                        let row = l * FEATURES..(l + 1) * FEATURES;
                        out.final_features[row.clone()].copy_from_slice(&out.features[row]);
                        let (index, episode) = (self.world_index[l], self.episode[l].wrapping_add(1));
                        self.generate(l, index, episode, ctx, spec);
                    }
                }
                self.start_episodes(reset, ctx);
                self.write_features(p, out.features);
            }
        }
    }

    /// Controls for every slot: `(acc, steer_rate)`, already clamped to the bounds.
    #[inline(always)]
    fn controls(&self, p: &Params, ego: EgoControl) -> ([F8; SLOTS], [F8; SLOTS]) {
        let mut acc = [F8::splat(0.0); SLOTS];
        let mut steer = [F8::splat(0.0); SLOTS];
        let first = if matches!(ego, EgoControl::Given(_)) { 1 } else { 0 };
        let occ = self.occupied();
        let alive = self.alive_masks();
        for k in first..SLOTS {
            if !occ[k] {
                continue; // never applied: `integrate` skips the slot
            }
            let (a, s) = self.manual_policy(p, k, &occ, &alive);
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

    /// The aggressive rule-following policy for slot `i` (SPEC section 3): IDM towards the
    /// nearest leader in its lane and a virtual stopped leader at the stop point until it may
    /// go; lane keeping towards its lane's centre. Every branch of the law is computed and
    /// the lane's case selected, so the eight worlds run in SIMD lanes.
    #[inline(always)]
    pub(crate) fn manual_policy(
        &self,
        p: &Params,
        i: usize,
        occ: &[bool; SLOTS],
        alive: &[M8; SLOTS],
    ) -> (F8, F8) {
        let lay = &p.layout;
        let splat = F8::splat;
        let inf = splat(f32::INFINITY);
        let zero = splat(0.0);
        let s_i = F8(self.along[i]);
        let lat_i = F8(self.lat[i]);
        // Nearest leader: same road (so the same road frame), ahead, laterally overlapping.
        let mut gap = inf;
        let mut v_lead = zero;
        for j in 0..SLOTS {
            if j == i || !occ[j] {
                continue;
            }
            let same = alive[j] & M8::eq_u8s(&self.road[j], &self.road[i]);
            let ds = F8(self.along[j]) - s_i;
            let g = ds - p.length;
            let beside = (F8(self.lat[j]) - lat_i).abs().lt(splat(p.follow_band));
            let cand = same & ds.gt(zero) & beside & g.lt(gap);
            gap = cand.select(g, gap);
            v_lead = cand.select(F8(self.v[j]), v_lead);
        }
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
        let holding = !(M8::from_bools(&self.released[i]) | M8::from_bools(&self.cleared[i]));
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

    /// Explicit Euler on the pre-step state (SPEC section 2); inactive lanes stay frozen, and
    /// so do dead vehicles (bitwise, so that skipping an all-dead slot is exact).
    #[inline(always)]
    fn integrate(&mut self, p: &Params, acc: &[F8; SLOTS], steer: &[F8; SLOTS], active: M8) {
        // dt = 0 freezes a lane (p.dt * 1.0 is p.dt exactly).
        let dt = p.dt * active.select(F8::splat(1.0), F8::splat(0.0));
        let occ = self.occupied();
        for k in 0..SLOTS {
            if !occ[k] {
                continue;
            }
            let moves = active & M8::from_bools(&self.alive[k]);
            let x = Pose8 {
                px: F8(self.px[k]),
                py: F8(self.py[k]),
                theta: F8(self.theta[k]),
                v: F8(self.v[k]),
                psi: F8(self.psi[k]),
            };
            let y = euler_step8(
                x,
                F8(self.cos[k]),
                F8(self.sin[k]),
                acc[k],
                steer[k],
                dt,
                &p.model,
            );
            let keep_dead = |new: F8, old: F8| moves.select(new, old).0;
            self.px[k] = keep_dead(y.px, x.px);
            self.py[k] = keep_dead(y.py, x.py);
            self.theta[k] = keep_dead(y.theta, x.theta);
            self.v[k] = keep_dead(y.v, x.v);
            self.psi[k] = keep_dead(y.psi, x.psi);
            self.acc[k] = keep_dead(acc[k], F8(self.acc[k]));
            self.steer_rate[k] = keep_dead(steer[k], F8(self.steer_rate[k]));
        }
    }

    /// Refreshes the derived arrays and removes actors whose centre passed their section end.
    #[inline(always)]
    fn refresh_and_remove(&mut self, p: &Params, active: M8) {
        let lay = &p.layout;
        let occ = self.occupied();
        for k in 0..SLOTS {
            if !occ[k] {
                continue; // frozen pose: the derived arrays are still those of that pose
            }
            let (s, c) = sin_cos8(F8(self.theta[k]));
            let cx = F8(self.px[k]) + lay.centre_offset * c;
            let cy = F8(self.py[k]) + lay.centre_offset * s;
            let cross = !M8::eq_u8(&self.road[k], 0);
            let along = cross.select(cy, cx);
            self.cos[k] = c.0;
            self.sin[k] = s.0;
            self.cx[k] = cx.0;
            self.cy[k] = cy.0;
            self.along[k] = along.0;
            self.lat[k] = cross.select(-cx, cy).0;
            if k == 0 {
                continue; // the ego's exit is the goal, handled in `ego_outcome`
            }
            let end = cross.select(F8::splat(lay.section[1][1]), F8::splat(lay.section[0][1]));
            let gone = active & along.gt(end);
            self.alive[k] = M8::from_bools(&self.alive[k]).and_not(gone).to_bools();
        }
    }

    /// The labelling function for every vehicle (SPEC section 4). Idempotent on an unchanged
    /// state, so re-running it after a reset leaves other lanes as they were.
    #[inline(always)]
    fn label(&mut self, p: &Params, active: M8) {
        let lay = &p.layout;
        let splat = F8::splat;
        let alive = self.alive_masks();
        let occ = self.occupied();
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
            let entered = M8::from_bools(&self.entered_box[k]) | inside;
            self.entered_box[k] = entered.to_bools();
            let leaves = alive[k] & entered.and_not(inside);
            self.cleared[k] = (M8::from_bools(&self.cleared[k]) | leaves).to_bools();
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
        for l in 0..LANES {
            self.label_ego_lanes(p, l);
        }
        self.label_v_ref(p, &alive);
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
    fn label_v_ref(&mut self, p: &Params, alive: &[M8; SLOTS]) {
        let splat = F8::splat;
        let zero = splat(0.0);
        let lay = &p.layout;
        let ex = F8(self.cx[0]);
        let curve = |d: F8| (2.0 * p.idm_b * d.max(zero)).sqrt().min(splat(p.speed_limit));
        let holding = !(M8::from_bools(&self.released[0]) | M8::from_bools(&self.cleared[0]));
        let stopped = M8::has_bit(&self.mask[0], P::HasStoppedInStopRegion.bit());
        let to_stop = splat(lay.stop_point[0]) - ex;
        let at_stop = stopped.select(zero, curve(to_stop));
        let mut v_ref = holding.select(at_stop, splat(p.speed_limit));
        let occ = self.occupied();
        for j in (1..SLOTS).filter(|&j| occ[j]) {
            let ahead = F8(self.cx[j]) - ex;
            let parked = alive[j]
                & M8::eq_u8(&self.road[j], 0)
                & M8::eq_u8s(&self.lane[j], &self.lane[0])
                & F8(self.v[j]).le(splat(p.stop_speed))
                & ahead.gt(zero);
            let behind_it = curve(ahead - p.length - p.min_gap);
            v_ref = parked.select(v_ref.min(behind_it), v_ref);
        }
        self.v_ref = v_ref.0;
    }

    /// First come, first served: the earliest stop (ties: lower slot) among the vehicles
    /// still waiting or crossing has priority; with the box clear that releases it.
    #[inline(always)]
    fn label_priority(&mut self, alive: &[M8; SLOTS]) {
        let waiting: [M8; SLOTS] = std::array::from_fn(|k| {
            (alive[k] & M8::has_bit(&self.mask[k], P::HasStoppedInStopRegion.bit()))
                .and_not(M8::from_bools(&self.cleared[k]))
        });
        if !waiting.iter().fold(M8::FALSE, |a, &w| a | w).any() {
            return; // nobody waits in this chunk (the common case): no bit to set
        }
        let stop_tick: [I8; SLOTS] = std::array::from_fn(|k| I8(self.stop_tick[k]));
        for i in 0..SLOTS {
            let mut first = waiting[i];
            for j in 0..SLOTS {
                if j == i {
                    continue;
                }
                // The tie rule is known per pair: a lower slot wins ties.
                let earlier = if j < i {
                    stop_tick[j].le(stop_tick[i])
                } else {
                    stop_tick[j].lt(stop_tick[i])
                };
                first = first.and_not(waiting[j] & earlier);
            }
            let mask = first.bit(P::HigherPriority.bit());
            self.mask[i] = std::array::from_fn(|l| self.mask[i][l] | mask[l]);
            let release = first & M8::has_bit(&self.mask[i], P::IntersectionIsClear.bit());
            self.released[i] = (M8::from_bools(&self.released[i]) | release).to_bools();
        }
    }

    /// The ego's option-specific lane predicates (`in_initial_lane`, `in_target_lane`).
    #[inline(always)]
    pub(crate) fn label_ego_lanes(&mut self, p: &Params, l: usize) {
        let lay = &p.layout;
        let m = self.mask[0][l] & !(P::InInitialLane.bit() | P::InTargetLane.bit());
        if !self.alive[0][l] {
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

    /// Collision, off-road, goal and timeout checks, reward and monitors for the ego.
    #[inline(always)]
    fn ego_outcome(
        &mut self,
        ctx: &StepCtx,
        active: &[bool; LANES],
        prev_acc: &[f32; LANES],
        prev_steer: &[f32; LANES],
    ) {
        let p = ctx.p;
        let lay = &p.layout;
        // Collisions of the ego with any other vehicle (broad phase on centre distance; the
        // exact test only where some lane is near, which is rare).
        let mut hit = M8::FALSE;
        let reach2 = (2.0 * lay.half_length).powi(2) + (2.0 * lay.half_width).powi(2);
        let (ex, ey, ec, es) = (F8(self.cx[0]), F8(self.cy[0]), F8(self.cos[0]), F8(self.sin[0]));
        let occ = self.occupied();
        for j in (1..SLOTS).filter(|&j| occ[j]) {
            let (jx, jy) = (F8(self.cx[j]), F8(self.cy[j]));
            let (dx, dy) = (jx - ex, jy - ey);
            let near = M8::from_bools(&self.alive[j]) & (dx * dx + dy * dy).le(F8::splat(reach2));
            if near.any() {
                let (jc, js) = (F8(self.cos[j]), F8(self.sin[j]));
                hit = hit
                    | (near & obb_overlap8(ex, ey, ec, es, jx, jy, jc, js, lay.half_length, lay.half_width));
            }
        }
        let hit = hit.to_bools();
        let w = &p.weights;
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
            // Reward terms.
            let x = self.cx[0][l];
            let lat = self.cy[0][l];
            let v = self.v[0][l];
            let nearest = lay.lane_centre_lat(
                crate::layout::Road::Main,
                lay.nearest_lane(crate::layout::Road::Main, lat),
            );
            let stopped = P::HasStoppedInStopRegion.holds(mask);
            let v_ref = self.v_ref[l];
            let a = self.acc[0][l];
            let sr = self.steer_rate[0][l];
            let terms = [
                lat - nearest,
                wrap_angle(self.theta[0][l]),
                v - v_ref,
                (v_ref - v).min(0.0),
                a,
                (a - prev_acc[l]) / p.dt,
                sr,
                (sr - prev_steer[l]) / p.dt,
                v * v * tan(self.psi[0][l]) / p.wheelbase,
            ];
            let mut r = 0.0f32;
            for t in 0..N_TERMS {
                r -= w[t] * terms[t] * terms[t];
            }
            self.terms[l] = terms;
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

    /// Writes the `[LANES, FEATURES]` block of this chunk (live lanes only).
    #[inline(always)]
    pub fn write_features(&self, p: &Params, out: &mut [f32]) {
        let lay = &p.layout;
        let inv_h = 1.0 / p.horizon;
        // Neighbour selection: per role, the nearest slot (the first on ties) or -1 for none.
        let mut best = [I8::splat(-1); 6];
        let mut best_d = [F8::splat(f32::INFINITY); 6];
        let (ex, ey) = (F8(self.cx[0]), F8(self.cy[0]));
        let mid_y = F8::splat(0.5 * (lay.box_y[0] + lay.box_y[1]));
        let occ = self.occupied();
        for j in (1..SLOTS).filter(|&j| occ[j]) {
            let alive = M8::from_bools(&self.alive[j]);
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
            for (r, role) in roles.into_iter().enumerate() {
                let better = alive & role & d.lt(best_d[r]);
                best_d[r] = better.select(d, best_d[r]);
                best[r] = better.select_i(I8::splat(j as i32), best[r]);
            }
        }
        // Every feature is computed for the eight lanes at once (one column per feature),
        // then the columns are transposed into the rows of `out`.
        let splat = F8::splat;
        let zero = splat(0.0);
        let mut col = [zero; FEATURES];
        let (v, psi, mask) = (F8(self.v[0]), F8(self.psi[0]), self.mask[0]);
        let lat = ey;
        let main_lane_lat = |lane: F8| lay.surface_lat[0][0] + (lane + 0.5) * lay.lane_width;
        let reference = main_lane_lat(F8::from_u8(&self.ref_lane));
        let nearest = main_lane_lat(F8::from_u8(&self.lane[0]));
        let v_ref = F8(self.v_ref);
        let a_scale = p.accel_max.max(-p.accel_min);
        col[0] = v / p.v_max;
        col[1] = v_ref / p.v_max;
        col[REF_LANE_FEATURE] = (lat - reference) / (1.5 * lay.lane_width);
        col[3] = psi / p.psi_max;
        col[4] = v * tan8(psi) / p.wheelbase / p.max_yaw_rate;
        col[5] = wrap_angle8(F8(self.theta[0])) / std::f32::consts::PI;
        col[6] = F8::from_u8(&self.lane[0]);
        col[7] = (lat - nearest) / (0.5 * lay.lane_width);
        col[8] = F8(self.acc[0]) / a_scale;
        col[9] = F8(self.steer_rate[0]) / p.psi_dot_max;
        predicate_columns(
            &mask,
            &mut col[features::EGO..features::EGO + features::PREDICATES],
        );
        let tick = I8(std::array::from_fn(|l| self.tick[l] as i32));
        for role in 0..6 {
            // Gather the neighbour's fields per lane (slot 0 where there is none; masked below).
            let present = !best[role].lt(I8::splat(0));
            let j: [usize; LANES] = std::array::from_fn(|l| best[role].0[l].max(0) as usize);
            let gather = |a: &[[f32; LANES]; SLOTS]| F8(std::array::from_fn(|l| a[j[l]][l]));
            let m: [u32; LANES] = std::array::from_fn(|l| self.mask[j[l]][l]);
            let stop_tick = I8(std::array::from_fn(|l| self.stop_tick[j[l]][l]));
            let cleared = M8(std::array::from_fn(|l| {
                (self.cleared[j[l]][l] as u32).wrapping_neg()
            }));
            let waiting = M8::has_bit(&m, P::HasStoppedInStopRegion.bit()).and_not(cleared);
            let waited = (tick - stop_tick).to_f32() * p.dt / p.waited_scale;
            let mut block = [zero; features::NEIGHBOUR];
            block[0] = horizon_response8(ex - gather(&self.cx), inv_h);
            block[1] = horizon_response8(ey - gather(&self.cy), inv_h);
            block[2] = gather(&self.v) / p.v_max;
            block[3] = gather(&self.acc) / a_scale;
            block[4] = waiting.select(waited.min(splat(1.0)), zero);
            predicate_columns(&m, &mut block[5..]);
            // Selected in registers, then stored: a select into memory can become a masked
            // store, which is slow (microcoded) on AMD.
            let o = features::neighbour_offset(role);
            for (c, x) in col[o..o + features::NEIGHBOUR].iter_mut().zip(block) {
                *c = present.select(x, zero);
            }
        }
        if self.live.iter().all(|&l| l) {
            clamped_rows(&col, out);
        } else {
            // The last chunk of a batch: only its live lanes have rows.
            for l in (0..LANES).filter(|&l| self.live[l]) {
                let row = &mut out[l * FEATURES..(l + 1) * FEATURES];
                for (o, x) in row.iter_mut().zip(&col) {
                    *o = clamp(x.0[l], -1.0, 1.0);
                }
            }
        }
    }
}

/// The feature that depends on the reference lane (`ref_lane`, set by an option start): the
/// ego's lateral offset from that lane's centre.
pub(crate) const REF_LANE_FEATURE: usize = 2;

impl Chunk {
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
/// x86-64 it runs as 4x4 SSE transposes (SSE is baseline there, so both copies of the step
/// can use it): a quarter of the stores and none of the lane extracts of the scalar loop,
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

/// Distance response of the features, `math::horizon_response` on eight lanes.
#[inline(always)]
fn horizon_response8(d: F8, inv_h: f32) -> F8 {
    let zero = F8::splat(0.0);
    let m = (1.0 - d.abs() * inv_h).max(zero);
    d.lt(zero).select(-m, d.gt(zero).select(m, F8::splat(1.0)))
}

/// The `Predicate::FEATURE_BLOCK` bits of `mask` as 0/1 columns.
#[inline(always)]
fn predicate_columns(mask: &[u32; LANES], out: &mut [F8]) {
    for (o, p) in out.iter_mut().zip(P::FEATURE_BLOCK) {
        *o = M8::has_bit(mask, p.bit()).select(F8::splat(1.0), F8::splat(0.0));
    }
}

/// Within this distance (m) of the stop point a holding vehicle that no longer needs the
/// comfortable deceleration brakes fully instead of creeping on (queues moving up).
const STOP_HOLD_DISTANCE: f32 = 1.0;

/// `layout::obb_overlaps_aabb` on eight lanes (the same operations; tested bitwise below).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn obb_overlaps_aabb8(x: F8, y: F8, c: F8, s: F8, hl: f32, hw: f32, box_x: [f32; 2], box_y: [f32; 2]) -> M8 {
    let bhx = 0.5 * (box_x[1] - box_x[0]);
    let bhy = 0.5 * (box_y[1] - box_y[0]);
    let dx = 0.5 * (box_x[0] + box_x[1]) - x;
    let dy = 0.5 * (box_y[0] + box_y[1]) - y;
    let ac = c.abs();
    let as_ = s.abs();
    let sep_x = dx.abs().gt(bhx + hl * ac + hw * as_);
    let sep_y = dy.abs().gt(bhy + hl * as_ + hw * ac);
    let sep_u = (dx * c + dy * s).abs().gt(hl + bhx * ac + bhy * as_);
    let sep_n = (-dx * s + dy * c).abs().gt(hw + bhx * as_ + bhy * ac);
    !(sep_x | sep_y | sep_u | sep_n)
}

/// `layout::obb_overlap` on eight lanes (the same operations; tested bitwise below).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn obb_overlap8(ax: F8, ay: F8, ac: F8, as_: F8, bx: F8, by: F8, bc: F8, bs: F8, hl: f32, hw: f32) -> M8 {
    let dx = bx - ax;
    let dy = by - ay;
    let cc = (ac * bc + as_ * bs).abs();
    let cs = (ac * bs - as_ * bc).abs();
    let sep_ua = (dx * ac + dy * as_).abs().gt(hl + hl * cc + hw * cs);
    let sep_na = (-dx * as_ + dy * ac).abs().gt(hw + hl * cs + hw * cc);
    let sep_ub = (dx * bc + dy * bs).abs().gt(hl + hl * cc + hw * cs);
    let sep_nb = (-dx * bs + dy * bc).abs().gt(hw + hl * cs + hw * cc);
    !(sep_ua | sep_na | sep_ub | sep_nb)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::{obb_overlap, obb_overlaps_aabb};
    use crate::world::rules::Rules;
    use crate::{EngineConfig, ScenarioSet, TrafficScenario};

    /// The per-step outputs' bits of one chunk (features, final features, rewards).
    fn bits(out: &mut crate::world::Outputs) -> Vec<u32> {
        let o = out.chunk(0);
        o.features
            .iter()
            .chain(o.final_features.iter())
            .chain(o.reward.iter())
            .map(|x| x.to_bits())
            .collect()
    }

    /// `step` (dispatched: the AVX2 copy on a CPU that has it) and `step_impl` called here
    /// (compiled for the build's baseline target) must agree bit for bit, over manual and
    /// given controls and both auto-reset modes. On a CPU without AVX2 both run the portable
    /// copy and the test is trivially true.
    #[test]
    fn dispatched_step_equals_portable_step() {
        let cfg = EngineConfig::default();
        let p = Params::new(&cfg);
        let rules = Rules::new(&cfg.rules.global).unwrap();
        let generator = TrafficScenario::new(ScenarioSet::default().get("full-task").unwrap().clone());
        for auto_reset in [AutoReset::SameStep, AutoReset::NextStep] {
            let ctx = StepCtx {
                p: &p,
                rules: &rules,
                generator: &generator,
                seed: 3,
                auto_reset,
            };
            let mut spec = WorldSpec::default();
            let mut a = Chunk::new();
            for l in 0..LANES {
                a.generate(l, l as u64, 0, &ctx, &mut spec);
            }
            a.start_episodes([true; LANES], &ctx);
            let mut b = a.clone();
            let (mut out_a, mut out_b) = (
                crate::world::Outputs::new(LANES),
                crate::world::Outputs::new(LANES),
            );
            for t in 0..600 {
                let u: [[f32; 2]; LANES] = std::array::from_fn(|l| {
                    [
                        ((l * 5 + t) % 7) as f32 * 0.6 - 1.8,
                        ((l + t) % 3) as f32 * 0.4 - 0.4,
                    ]
                });
                let ego = if t % 2 == 0 {
                    EgoControl::Manual
                } else {
                    EgoControl::Given(&u)
                };
                a.step(ego, &ctx, &mut out_a.chunk(0), &mut spec);
                b.step_impl(ego, &ctx, &mut out_b.chunk(0), &mut spec);
                // Debug prints every f32 in its shortest round-trip form: equal text is equal bits.
                assert_eq!(format!("{a:?}"), format!("{b:?}"), "{auto_reset:?} tick {t}");
                assert_eq!(bits(&mut out_a), bits(&mut out_b), "{auto_reset:?} tick {t}");
            }
        }
    }

    #[test]
    fn eight_lane_overlap_tests_equal_the_scalar_ones() {
        let mut rng = crate::rng::Rng::new(17);
        let (hl, hw) = (2.0, 0.9);
        for _ in 0..500 {
            let mut lane = || {
                let th = rng.range_f32(-3.2, 3.2);
                (
                    rng.range_f32(40.0, 56.0),
                    rng.range_f32(-5.0, 11.0),
                    th.cos(),
                    th.sin(),
                )
            };
            let a: [(f32, f32, f32, f32); LANES] = std::array::from_fn(|_| lane());
            let b: [(f32, f32, f32, f32); LANES] = std::array::from_fn(|_| lane());
            let f8 = |v: &[(f32, f32, f32, f32); LANES], i: usize| {
                F8(std::array::from_fn(|l| [v[l].0, v[l].1, v[l].2, v[l].3][i]))
            };
            let (ax, ay, ac, as_) = (f8(&a, 0), f8(&a, 1), f8(&a, 2), f8(&a, 3));
            let (bx, by, bc, bs) = (f8(&b, 0), f8(&b, 1), f8(&b, 2), f8(&b, 3));
            let boxed = obb_overlaps_aabb8(ax, ay, ac, as_, hl, hw, [45.0, 51.0], [0.0, 6.0]).to_bools();
            let pair = obb_overlap8(ax, ay, ac, as_, bx, by, bc, bs, hl, hw).to_bools();
            for l in 0..LANES {
                let (x, y, c, s) = a[l];
                let o = b[l];
                assert_eq!(
                    boxed[l],
                    obb_overlaps_aabb(x, y, c, s, hl, hw, [45.0, 51.0], [0.0, 6.0])
                );
                assert_eq!(pair[l], obb_overlap(x, y, c, s, o.0, o.1, o.2, o.3, hl, hw));
            }
        }
    }
}
