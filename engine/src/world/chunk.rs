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

use crate::dynamics::{Model, Pose, euler_step};
use crate::features::{self, FEATURES};
use crate::layout::{Layout, obb_overlap, obb_overlaps_aabb};
use crate::math::{clamp, horizon_response, sin_cos, tan, wrap_angle};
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

            pub fn snapshot(&self, l: usize) -> WorldSnapshot {
                WorldSnapshot {
                    $($vf: std::array::from_fn(|k| self.$vf[k][l]),)*
                    $($wf: self.$wf[l],)*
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
        self.label(ctx.p, fresh);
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
    pub fn step(&mut self, ego: EgoControl, ctx: &StepCtx, out: &mut StepOut, spec: &mut WorldSpec) {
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
        let act: [f32; LANES] = std::array::from_fn(|l| if active[l] { 1.0 } else { 0.0 });

        // 2. Controls.
        let (acc, steer) = self.controls(p, ego);
        // 3. Dynamics.
        let prev_acc = self.acc[0];
        let prev_steer = self.steer_rate[0];
        self.integrate(p, &acc, &steer, &act);
        // 4. Derived kinematics and removal of actors that left their section.
        self.refresh_and_remove(p, &active);
        lanes(|l| self.tick[l] += active[l] as u32);
        // 5. Labels.
        self.label(p, active);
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
    fn controls(&self, p: &Params, ego: EgoControl) -> ([[f32; LANES]; SLOTS], [[f32; LANES]; SLOTS]) {
        let mut acc = [[0.0f32; LANES]; SLOTS];
        let mut steer = [[0.0f32; LANES]; SLOTS];
        let first = if matches!(ego, EgoControl::Given(_)) { 1 } else { 0 };
        for k in first..SLOTS {
            let (a, s) = self.manual_policy(p, k);
            acc[k] = a;
            steer[k] = s;
        }
        if let EgoControl::Given(u) = ego {
            lanes(|l| {
                // A NaN control (a broken policy) would poison the world: treat it as zero.
                let [a, psi_dot] = u[l].map(|x| if x.is_nan() { 0.0 } else { x });
                acc[0][l] = clamp(a, p.accel_min, p.accel_max);
                steer[0][l] = clamp(psi_dot, -p.psi_dot_max, p.psi_dot_max);
            });
        }
        // Parked vehicles never move.
        for k in 1..SLOTS {
            lanes(|l| {
                if self.kind[k][l] == Kind::Parked as u8 {
                    acc[k][l] = 0.0;
                    steer[k][l] = 0.0;
                }
            });
        }
        (acc, steer)
    }

    /// The aggressive rule-following policy for slot `i` (SPEC section 3): IDM towards the
    /// nearest leader in its lane and a virtual stopped leader at the stop point until it may
    /// go; lane keeping towards its lane's centre.
    pub(crate) fn manual_policy(&self, p: &Params, i: usize) -> ([f32; LANES], [f32; LANES]) {
        let lay = &p.layout;
        let mut acc = [0.0f32; LANES];
        let mut steer = [0.0f32; LANES];
        // Nearest leader: same road (so the same road frame), ahead, laterally overlapping.
        let mut gap = [f32::INFINITY; LANES];
        let mut v_lead = [0.0f32; LANES];
        for j in 0..SLOTS {
            if j == i {
                continue;
            }
            lanes(|l| {
                let same = self.alive[j][l] & (self.road[j][l] == self.road[i][l]);
                let ds = self.along[j][l] - self.along[i][l];
                let g = ds - p.length;
                let beside = (self.lat[j][l] - self.lat[i][l]).abs() < p.follow_band;
                let cand = same & (ds > 0.0) & beside & (g < gap[l]);
                gap[l] = if cand { g } else { gap[l] };
                v_lead[l] = if cand { self.v[j][l] } else { v_lead[l] };
            });
        }
        let s_i = self.along[i];
        let lat_i = self.lat[i];
        let sqrt_ab2 = 2.0 * (p.idm_a * p.idm_b).sqrt();
        lanes(|l| {
            let v = self.v[i][l];
            let cross = self.road[i][l] != 0;
            let vr = v / p.speed_limit;
            let free = 1.0 - (vr * vr) * (vr * vr);
            // Leader term.
            let dv = v - v_lead[l];
            let s_star = p.min_gap + (v * p.time_headway + v * dv / sqrt_ab2).max(0.0);
            let g = gap[l].max(0.05);
            let lead = if gap[l].is_finite() {
                (s_star / g) * (s_star / g)
            } else {
                0.0
            };
            // IDM alone brakes late and hard when closing fast (its braking can exceed the
            // brake bound and then undershoot the gap); cap it with the constant deceleration
            // that closes the speed difference exactly at the minimum gap, once that needs at
            // least the comfortable deceleration.
            let closing = (v - v_lead[l]).max(0.0);
            let need_lead = closing * closing / (2.0 * (gap[l] - p.min_gap).max(1e-3));
            let safe = if gap[l].is_finite() && need_lead >= p.idm_b {
                -need_lead
            } else {
                f32::INFINITY
            };
            // The stop point, until released or past the box: brake on the constant
            // deceleration profile that ends exactly there once it needs at least the
            // comfortable deceleration; hold with the brake when at (or past) the point.
            let holding = !self.released[i][l] && !self.cleared[i][l];
            let d = if cross {
                lay.stop_point[1]
            } else {
                lay.stop_point[0]
            } - s_i[l];
            let need = v * v / (2.0 * d.max(1e-3));
            let stop = if !holding {
                f32::INFINITY
            } else if d <= 0.0 || (d <= STOP_HOLD_DISTANCE && need < p.idm_b) {
                -p.max_brake
            } else if need >= p.idm_b {
                -need
            } else {
                f32::INFINITY
            };
            let a = (p.idm_a * (free - lead)).min(stop).min(safe);
            acc[l] = clamp(clamp(a, -p.max_brake, p.idm_a), p.accel_min, p.accel_max);
            // Lane keeping.
            let surface_lo = if cross {
                lay.surface_lat[1][0]
            } else {
                lay.surface_lat[0][0]
            };
            let lane_lat = surface_lo + (self.lane[i][l] as f32 + 0.5) * lay.lane_width;
            let e_lat = lat_i[l] - lane_lat;
            let road_dir = if cross { std::f32::consts::FRAC_PI_2 } else { 0.0 };
            let e_th = wrap_angle(self.theta[i][l] - road_dir);
            let psi_des = clamp(
                -(p.lateral_gain * e_lat + p.heading_gain * e_th),
                -p.psi_max,
                p.psi_max,
            );
            steer[l] = clamp(
                p.steer_gain * (psi_des - self.psi[i][l]),
                -p.psi_dot_max,
                p.psi_dot_max,
            );
        });
        (acc, steer)
    }

    /// Explicit Euler on the pre-step state (SPEC section 2); `act` zeroes frozen lanes.
    fn integrate(
        &mut self,
        p: &Params,
        acc: &[[f32; LANES]; SLOTS],
        steer: &[[f32; LANES]; SLOTS],
        act: &[f32; LANES],
    ) {
        for k in 0..SLOTS {
            lanes(|l| {
                let model = Model {
                    dt: p.dt * act[l],
                    ..p.model
                };
                let x = Pose {
                    px: self.px[k][l],
                    py: self.py[k][l],
                    theta: self.theta[k][l],
                    v: self.v[k][l],
                    psi: self.psi[k][l],
                };
                let y = euler_step(x, self.cos[k][l], self.sin[k][l], acc[k][l], steer[k][l], &model);
                self.px[k][l] = y.px;
                self.py[k][l] = y.py;
                self.theta[k][l] = y.theta;
                self.v[k][l] = y.v;
                self.psi[k][l] = y.psi;
                if act[l] > 0.0 {
                    self.acc[k][l] = acc[k][l];
                    self.steer_rate[k][l] = steer[k][l];
                }
            });
        }
    }

    /// Refreshes the derived arrays and removes actors whose centre passed their section end.
    fn refresh_and_remove(&mut self, p: &Params, active: &[bool; LANES]) {
        let lay = &p.layout;
        for k in 0..SLOTS {
            lanes(|l| self.refresh_vehicle(k, l, lay));
            if k == 0 {
                continue; // the ego's exit is the goal, handled in `ego_outcome`
            }
            lanes(|l| {
                let end = if self.road[k][l] != 0 {
                    lay.section[1][1]
                } else {
                    lay.section[0][1]
                };
                let gone = active[l] & (self.along[k][l] > end);
                self.alive[k][l] &= !gone;
            });
        }
    }

    /// The labelling function for every vehicle (SPEC section 4). Idempotent on an unchanged
    /// state, so re-running it after a reset leaves other lanes as they were.
    fn label(&mut self, p: &Params, active: [bool; LANES]) {
        let lay = &p.layout;
        let mut in_box = [[false; LANES]; SLOTS];
        let mut n_box = [0u32; LANES];
        for k in 0..SLOTS {
            lanes(|l| {
                let b = self.alive[k][l]
                    && obb_overlaps_aabb(
                        self.cx[k][l],
                        self.cy[k][l],
                        self.cos[k][l],
                        self.sin[k][l],
                        lay.half_length,
                        lay.half_width,
                        lay.box_x,
                        lay.box_y,
                    );
                in_box[k][l] = b;
                n_box[l] += b as u32;
            });
        }
        // Region predicates, stop bookkeeping, box entry and exit; branch-free so the
        // lane loop vectorises.
        const STICKY: u32 = P::HasEnteredStopRegion.bit() | P::HasStoppedInStopRegion.bit();
        let bit = |b: bool, p: P| (b as u32) << (p as u32);
        for k in 0..SLOTS {
            lanes(|l| {
                let alive = self.alive[k][l];
                let cross = self.road[k][l] != 0;
                let (along, lat) = (self.along[k][l], self.lat[k][l]);
                let surface = if cross {
                    lay.surface_lat[1]
                } else {
                    lay.surface_lat[0]
                };
                let region = if cross {
                    lay.stop_region[1]
                } else {
                    lay.stop_region[0]
                };
                let start = if cross {
                    lay.section[1][0]
                } else {
                    lay.section[0][0]
                };
                let on_surface = (lat >= surface[0]) & (lat <= surface[1]);
                let in_stop = on_surface & (along >= region[0]) & (along <= region[1]);
                let forward = if cross { self.sin[k][l] } else { self.cos[k][l] } > 0.0;
                let on_route = on_surface & forward & (along >= start - lay.half_length);
                let old = self.mask[k][l];
                let had_stopped = P::HasStoppedInStopRegion.holds(old);
                let stops_now = in_stop & (self.v[k][l] <= p.stop_speed) & active[l];
                self.stop_tick[k][l] = if stops_now & !had_stopped {
                    self.tick[l] as i32
                } else {
                    self.stop_tick[k][l]
                };
                let inside = in_box[k][l];
                let entered = self.entered_box[k][l] | inside;
                self.entered_box[k][l] = entered;
                self.cleared[k][l] |= entered & !inside;
                let m = (old & STICKY)
                    | bit(in_stop, P::InStopRegion)
                    | bit(!in_stop, P::NotInStopRegion)
                    | bit(in_stop, P::HasEnteredStopRegion)
                    | bit(stops_now, P::HasStoppedInStopRegion)
                    | bit(inside, P::InIntersection)
                    | bit(self.v[k][l] > p.speed_limit, P::OverSpeedLimit)
                    | bit(on_route, P::OnRoute)
                    | bit(n_box[l] == inside as u32, P::IntersectionIsClear);
                self.mask[k][l] = if alive { m } else { 0 };
            });
        }
        // First come, first served: the earliest stop (ties: lower slot) among the vehicles
        // still waiting or crossing has priority.
        let waiting: [[bool; LANES]; SLOTS] = std::array::from_fn(|k| {
            std::array::from_fn(|l| {
                self.alive[k][l] && P::HasStoppedInStopRegion.holds(self.mask[k][l]) && !self.cleared[k][l]
            })
        });
        for i in 0..SLOTS {
            let mut first = waiting[i];
            for j in 0..SLOTS {
                if j == i {
                    continue;
                }
                lanes(|l| {
                    let earlier = self.stop_tick[j][l] < self.stop_tick[i][l]
                        || (self.stop_tick[j][l] == self.stop_tick[i][l] && j < i);
                    if waiting[j][l] && earlier {
                        first[l] = false;
                    }
                });
            }
            lanes(|l| {
                if first[l] {
                    self.mask[i][l] |= P::HigherPriority.bit();
                    if P::IntersectionIsClear.holds(self.mask[i][l]) {
                        self.released[i][l] = true;
                    }
                }
            });
        }
        for l in 0..LANES {
            self.label_ego_lanes(p, l);
        }
    }

    /// The ego's option-specific lane predicates (`in_initial_lane`, `in_target_lane`).
    fn label_ego_lanes(&mut self, p: &Params, l: usize) {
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
    fn ego_outcome(
        &mut self,
        ctx: &StepCtx,
        active: &[bool; LANES],
        prev_acc: &[f32; LANES],
        prev_steer: &[f32; LANES],
    ) {
        let p = ctx.p;
        let lay = &p.layout;
        // Collisions of the ego with any other vehicle (broad phase on centre distance).
        let mut hit = [false; LANES];
        let reach2 = (2.0 * lay.half_length).powi(2) + (2.0 * lay.half_width).powi(2);
        for j in 1..SLOTS {
            lanes(|l| {
                let dx = self.cx[j][l] - self.cx[0][l];
                let dy = self.cy[j][l] - self.cy[0][l];
                if self.alive[j][l] && dx * dx + dy * dy <= reach2 {
                    hit[l] |= obb_overlap(
                        self.cx[0][l],
                        self.cy[0][l],
                        self.cos[0][l],
                        self.sin[0][l],
                        self.cx[j][l],
                        self.cy[j][l],
                        self.cos[j][l],
                        self.sin[j][l],
                        lay.half_length,
                        lay.half_width,
                    );
                }
            });
        }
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
            let v_ref = p.v_ref(x, stopped);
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
    pub fn write_features(&self, p: &Params, out: &mut [f32]) {
        let lay = &p.layout;
        let inv_h = 1.0 / p.horizon;
        // Neighbour selection per lane: best slot per role, or none.
        let mut best = [[usize::MAX; 6]; LANES];
        let mut best_d = [[f32::INFINITY; 6]; LANES];
        for j in 1..SLOTS {
            lanes(|l| {
                if !self.alive[j][l] {
                    return;
                }
                let dx = self.cx[j][l] - self.cx[0][l];
                let dy = self.cy[j][l] - self.cy[0][l];
                let (role, d) = if self.road[j][l] == 0 {
                    let same = self.lane[j][l] == self.lane[0][l];
                    let base = if same { 0 } else { 2 };
                    (base + (dx <= 0.0) as usize, dx.abs())
                } else {
                    let left = self.cy[j][l] >= 0.5 * (lay.box_y[0] + lay.box_y[1]);
                    (if left { 4 } else { 5 }, (dx * dx + dy * dy).sqrt())
                };
                if d < best_d[l][role] {
                    best_d[l][role] = d;
                    best[l][role] = j;
                }
            });
        }
        for l in 0..LANES {
            if !self.live[l] {
                continue;
            }
            let f = &mut out[l * FEATURES..(l + 1) * FEATURES];
            let lat = self.cy[0][l];
            let v = self.v[0][l];
            let mask = self.mask[0][l];
            let reference = lay.lane_centre_lat(crate::layout::Road::Main, self.ref_lane[l]);
            let nearest = lay.lane_centre_lat(crate::layout::Road::Main, self.lane[0][l]);
            let stopped = P::HasStoppedInStopRegion.holds(mask);
            let psi = self.psi[0][l];
            f[0] = v / p.v_max;
            f[1] = p.v_ref(self.cx[0][l], stopped) / p.v_max;
            f[2] = (lat - reference) / (1.5 * lay.lane_width);
            f[3] = psi / p.psi_max;
            f[4] = v * tan(psi) / p.wheelbase / p.max_yaw_rate;
            f[5] = wrap_angle(self.theta[0][l]) / std::f32::consts::PI;
            f[6] = self.lane[0][l] as f32;
            f[7] = (lat - nearest) / (0.5 * lay.lane_width);
            f[8] = self.acc[0][l] / p.accel_max.max(-p.accel_min);
            f[9] = self.steer_rate[0][l] / p.psi_dot_max;
            predicate_block(mask, &mut f[features::EGO..features::EGO + features::PREDICATES]);
            for role in 0..6 {
                let o = features::neighbour_offset(role);
                let block = &mut f[o..o + features::NEIGHBOUR];
                let j = best[l][role];
                if j == usize::MAX {
                    block.fill(0.0);
                    continue;
                }
                block[0] = horizon_response(self.cx[0][l] - self.cx[j][l], inv_h);
                block[1] = horizon_response(self.cy[0][l] - self.cy[j][l], inv_h);
                block[2] = self.v[j][l] / p.v_max;
                block[3] = self.acc[j][l] / p.accel_max.max(-p.accel_min);
                let m = self.mask[j][l];
                block[4] = if P::HasStoppedInStopRegion.holds(m) && !self.cleared[j][l] {
                    ((self.tick[l] as i32 - self.stop_tick[j][l]) as f32 * p.dt / p.waited_scale).min(1.0)
                } else {
                    0.0
                };
                predicate_block(m, &mut block[5..]);
            }
            for x in f.iter_mut() {
                *x = clamp(*x, -1.0, 1.0);
            }
        }
    }
}

/// Within this distance (m) of the stop point a holding vehicle that no longer needs the
/// comfortable deceleration brakes fully instead of creeping on (queues moving up).
const STOP_HOLD_DISTANCE: f32 = 1.0;

fn predicate_block(mask: u32, out: &mut [f32]) {
    for (o, p) in out.iter_mut().zip(P::FEATURE_BLOCK) {
        *o = if p.holds(mask) { 1.0 } else { 0.0 };
    }
}
