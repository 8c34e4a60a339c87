//! One chunk of `LANES` worlds in struct-of-arrays form, and the world step over it.
//!
//! Layout: every per-vehicle field is `[[T; LANES]; SLOTS]` (slot-major, so the loops over a
//! slot's lanes vectorise: one 8-wide SIMD lane per world), every per-world field is
//! `[T; LANES]`. The vehicles' booleans are `Flag`s (lane masks, 0 or all ones), so that a
//! slot's eight load as an `M8` with no conversion; the derived arrays (centres, the heading's
//! sine and cosine, tan of the steering angle) are recomputed only where their input changed.
//! A chunk is a plain value (no heap), a few KiB, so a worker keeps it in L1 while it steps.
//! Worlds never interact, so chunks are stepped independently and the result cannot depend
//! on the thread count or on which chunk a world sits in.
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
use crate::math::simd::{F8, Flag, I8, M8};
use crate::math::{clamp, clamp8, sin_cos, sin_cos8, tan, tan8, wrap_angle8};
use crate::predicates::Predicate as P;
use crate::rng::Rng;
use crate::scenario::{Generator, Kind, WorldSpec};
use crate::world::rules::{MAX_MONITORS, NO_FORMULA, Rules};
use crate::world::{AutoReset, Params, Reason, StepOut};
use crate::{LANES, SLOTS};

mod feature_rows;
mod labels;
mod outcome;
mod traffic;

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

/// One byte, as a bool: a snapshot's bytes do not depend on how a chunk stores its flags.
impl Plain for Flag {
    fn put(&self, out: &mut Vec<u8>) {
        self.get().put(out);
    }
    fn get(input: &mut &[u8]) -> Option<Self> {
        bool::get(input).map(Flag::of)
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
            /// tan of the steering angle: the heading's rate, the features' yaw rate and the
            /// reward's lateral acceleration all read it, once per change of `psi`.
            pub tan_psi: [[f32; LANES]; SLOTS],
            /// Footprint centre in the vehicle's own road frame (see `layout`).
            pub along: [[f32; LANES]; SLOTS],
            pub lat: [[f32; LANES]; SLOTS],
        }

        /// The complete state of one world, copied out of (and back into) a chunk lane:
        /// what the planner forks. Plain data, about 0.7 KiB.
        #[derive(Clone, Debug)]
        pub struct WorldSnapshot {
            $(pub(crate) $vf: [$vt; SLOTS],)*
            $(pub(crate) $wf: $wt,)*
            /// The world's features at the snapshot (a function of the fields above, kept
            /// so a restore copies them instead of computing a whole chunk's again).
            pub(crate) features: [f32; FEATURES],
            /// Whether `features` are the state's: false for a snapshot of a batch with lazy
            /// features taken while its chunk's were out of date (a restore then marks the
            /// chunk out of date too). Not in `to_bytes`: only fresh snapshots are saved.
            pub(crate) features_fresh: bool,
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
                    tan_psi: [[0.0; LANES]; SLOTS],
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
                    features_fresh: true,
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

        /// The same world: the same state, and the same features where both snapshots have
        /// them up to date (they are a function of the state; a snapshot of a batch with lazy
        /// features may lack them).
        impl PartialEq for WorldSnapshot {
            fn eq(&self, other: &WorldSnapshot) -> bool {
                $(self.$vf == other.$vf &&)*
                $(self.$wf == other.$wf &&)*
                (!(self.features_fresh && other.features_fresh) || self.features == other.features)
            }
        }

        impl WorldSnapshot {
            /// The snapshot as bytes: every field in declaration order, little-endian, bools
            /// as one byte (what a training checkpoint stores of its worlds).
            pub fn to_bytes(&self, out: &mut Vec<u8>) {
                debug_assert!(self.features_fresh, "a snapshot with out-of-date features is never saved");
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
                    features_fresh: true,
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
        alive: Flag = Flag::FALSE,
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
        released: Flag = Flag::FALSE,
        /// Its footprint has overlapped the intersection box.
        entered_box: Flag = Flag::FALSE,
        /// It has left the intersection behind it (or spawned past it).
        cleared: Flag = Flag::FALSE,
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

/// `Chunk::slots`: `alive` as lane masks, and the slots alive in some lane.
#[derive(Clone, Copy)]
pub(super) struct Slots {
    pub occ: [bool; SLOTS],
    pub alive: [M8; SLOTS],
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
    /// Whether the step writes the features (false: the batch's lazy features; a same-step
    /// auto-reset writes them anyway, since the terminal features are copied out).
    pub features: bool,
}

/// `f(l)` for every lane. A plain loop: `Iterator::for_each` stayed an out-of-line call,
/// compiled without the step's AVX2.
#[inline(always)]
fn lanes<F: FnMut(usize)>(mut f: F) {
    for l in 0..LANES {
        f(l);
    }
}

impl Chunk {
    /// The step's per-world outputs of the live lanes, and a next-step auto-reset scheduled.
    /// `ALL`: every lane is live, and the loop runs without a branch (branching on `live`, it
    /// was 4% of a full chunk's step; a chunk of one live world keeps the branch, which skips
    /// the other seven).
    #[inline(always)]
    fn write_outputs<const ALL: bool>(&mut self, ctx: &StepCtx, active: &[bool; LANES], out: &mut StepOut) {
        let next_step = ctx.auto_reset == AutoReset::NextStep;
        let reward = &mut out.reward[..LANES];
        let (terminated, truncated) = (&mut out.terminated[..LANES], &mut out.truncated[..LANES]);
        let (reason, episode_return) = (&mut out.reason[..LANES], &mut out.episode_return[..LANES]);
        let ticks = &mut out.ticks[..LANES];
        for l in 0..LANES {
            if !ALL && !self.live[l] {
                continue;
            }
            let timeout = self.reason[l] == Reason::Timeout as u8;
            let ended = active[l] & self.done[l];
            reward[l] = if active[l] { self.reward[l] } else { 0.0 };
            terminated[l] = ended & !timeout;
            truncated[l] = active[l] & timeout;
            reason[l] = Reason::from_u8(if active[l] {
                self.reason[l]
            } else {
                Reason::Running as u8
            });
            self.pending_reset[l] |= next_step & ended;
            episode_return[l] = self.episode_return[l];
            ticks[l] = self.tick[l];
        }
    }

    /// `alive` as lane masks, and the slots that hold a live vehicle in at least one lane. A
    /// slot that is dead in all eight lanes is skipped by every phase of the step: dead
    /// vehicles are frozen (no control, no motion, no label bits), so skipping their slot
    /// changes nothing, and with five cars in eight slots it saves about a quarter of the
    /// vehicle work. A step reads it twice, before the move and after the removals, not once
    /// per phase (the profile put 5% of the step's samples on those eight reductions a tick;
    /// the A/B of the change was within noise).
    #[inline(always)]
    fn slots(&self) -> Slots {
        let mut alive = [M8::FALSE; SLOTS];
        let mut occ = [false; SLOTS];
        for k in 0..SLOTS {
            alive[k] = M8::from_flags(&self.alive[k]);
            occ[k] = alive[k].any();
        }
        Slots { occ, alive }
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
        self.tan_psi[k][l] = tan(self.psi[k][l]);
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
            self.psi[k][l] = v.steering.clamp(-ctx.p.psi_max, ctx.p.psi_max);
            self.alive[k][l] = Flag::TRUE;
            self.kind[k][l] = v.kind as u8;
            self.road[k][l] = road as u8;
            self.lane[k][l] = v.lane;
            if let Some(ago) = v.stopped_for {
                self.mask[k][l] |= P::HasStoppedInStopRegion.bit() | P::HasEnteredStopRegion.bit();
                self.stop_tick[k][l] = -((ago / dt).round() as i32);
            }
            if v.s > layout.box_s[road as usize][1] {
                self.cleared[k][l] = Flag::TRUE;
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
    /// `#[inline(always)]` so that it is compiled into (and for) each copy, except the
    /// features' 8x8 AVX transpose, a function of its own compiled for AVX (`AVX` picks it).
    /// The copies give bitwise-identical results (see `simd` and the test
    /// `dispatched_step_equals_portable_step`).
    pub fn step(&mut self, ego: EgoControl, ctx: &StepCtx, out: &mut StepOut, spec: &mut WorldSpec) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has the features `step_avx2` is compiled for.
            return unsafe { self.step_avx2(ego, ctx, out, spec) };
        }
        self.step_impl::<false>(ego, ctx, out, spec)
    }

    /// `step_impl` compiled for AVX2 + FMA (no FMA is emitted: Rust never contracts `a * b + c`).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn step_avx2(&mut self, ego: EgoControl, ctx: &StepCtx, out: &mut StepOut, spec: &mut WorldSpec) {
        self.step_impl::<true>(ego, ctx, out, spec)
    }

    /// The step itself, for whichever target the caller is compiled for; `AVX` (true only in
    /// `step_avx2`) lets the features use AVX instructions the portable copy may not.
    #[inline(always)]
    fn step_impl<const AVX: bool>(
        &mut self,
        ego: EgoControl,
        ctx: &StepCtx,
        out: &mut StepOut,
        spec: &mut WorldSpec,
    ) {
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
        let before = self.slots();
        let (acc, steer) = self.controls(p, ego, &before);
        // 3. Dynamics.
        let prev_acc = self.acc[0];
        let prev_steer = self.steer_rate[0];
        let turned = self.integrate(p, &acc, &steer, act, &before);
        // 4. Derived kinematics and removal of actors that left their section.
        self.refresh_and_remove(p, act, &turned, &before.occ);
        lanes(|l| self.tick[l] += active[l] as u32);
        // 5. Labels (on who is still alive).
        let after = self.slots();
        self.label_slots(p, act, &after);
        // 6. The ego's outcome.
        self.ego_outcome(ctx, &active, &prev_acc, &prev_steer, &after);
        // 7. Features, outputs, same-step auto-reset.
        if ctx.features || ctx.auto_reset == AutoReset::SameStep {
            self.write_features_slots::<AVX>(p, out.features, &after);
        }
        if self.live == [true; LANES] {
            self.write_outputs::<true>(ctx, &active, out);
        } else {
            self.write_outputs::<false>(ctx, &active, out);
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
                self.write_features::<AVX>(p, out.features);
            }
        }
    }

    /// Explicit Euler on the pre-step state (SPEC section 2); inactive lanes stay frozen, and
    /// so do dead vehicles (bitwise, so that skipping an all-dead slot is exact). `tan_psi` is
    /// recomputed only in slots whose steering angle changed, and the return value says, per
    /// slot, whether any lane's heading changed (its bits), so that `refresh_and_remove`
    /// recomputes the sine and cosine only there: traffic drives straight with the wheels
    /// centred, and the polynomials of `sin_cos8` (two of them for `tan8`) were about a fifth
    /// of the step.
    #[inline(always)]
    fn integrate(
        &mut self,
        p: &Params,
        acc: &[F8; SLOTS],
        steer: &[F8; SLOTS],
        active: M8,
        slots: &Slots,
    ) -> [bool; SLOTS] {
        // dt = 0 freezes a lane (p.dt * 1.0 is p.dt exactly).
        let dt = p.dt * active.select(F8::splat(1.0), F8::splat(0.0));
        let mut turned = [false; SLOTS];
        for k in 0..SLOTS {
            if !slots.occ[k] {
                continue;
            }
            let moves = active & slots.alive[k];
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
                F8(self.tan_psi[k]),
                acc[k],
                steer[k],
                dt,
                &p.model,
            );
            let keep_dead = |new: F8, old: F8| moves.select(new, old).0;
            self.px[k] = keep_dead(y.px, x.px);
            self.py[k] = keep_dead(y.py, x.py);
            let theta = keep_dead(y.theta, x.theta);
            turned[k] = (0..LANES).any(|l| theta[l].to_bits() != x.theta.0[l].to_bits());
            self.theta[k] = theta;
            self.v[k] = keep_dead(y.v, x.v);
            let psi = keep_dead(y.psi, x.psi);
            if (0..LANES).any(|l| psi[l].to_bits() != x.psi.0[l].to_bits()) {
                self.tan_psi[k] = tan8(F8(psi)).0;
            }
            self.psi[k] = psi;
            self.acc[k] = keep_dead(acc[k], F8(self.acc[k]));
            self.steer_rate[k] = keep_dead(steer[k], F8(self.steer_rate[k]));
        }
        turned
    }

    /// Refreshes the derived arrays and removes actors whose centre passed their section end.
    /// The sine and cosine are recomputed only in slots whose heading `turned` this tick: the
    /// others' are still `sin_cos8` of their unchanged heading (set here or by
    /// `refresh_vehicle`, whose scalar `sin_cos` has the same bits).
    #[inline(always)]
    fn refresh_and_remove(&mut self, p: &Params, active: M8, turned: &[bool; SLOTS], occ: &[bool; SLOTS]) {
        let lay = &p.layout;
        for k in 0..SLOTS {
            if !occ[k] {
                continue; // frozen pose: the derived arrays are still those of that pose
            }
            let (s, c) = if turned[k] {
                sin_cos8(F8(self.theta[k]))
            } else {
                (F8(self.sin[k]), F8(self.cos[k]))
            };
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
            self.alive[k] = M8::from_flags(&self.alive[k]).and_not(gone).to_flags();
        }
    }
}

/// The feature that depends on the reference lane (`ref_lane`, set by an option start): the
/// ego's lateral offset from that lane's centre.
pub(crate) const REF_LANE_FEATURE: usize = 2;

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

    /// First come, first served, against its definition pair by pair: a waiting vehicle has
    /// priority when no other waiting vehicle stopped earlier, or at the same tick from a
    /// lower slot. Random waits, clears, deaths and stop ticks (ties on purpose).
    #[test]
    fn priority_is_the_earliest_stop_lowest_slot_first() {
        let mut rng = Rng::new(17);
        for _ in 0..2_000 {
            let mut c = Chunk::new();
            for k in 0..SLOTS {
                for l in 0..LANES {
                    c.alive[k][l] = Flag::of(rng.chance(0.8));
                    c.cleared[k][l] = Flag::of(rng.chance(0.2));
                    c.stop_tick[k][l] = rng.below(4) as i32 - 1;
                    let stopped = rng.chance(0.6);
                    let clear = rng.chance(0.5);
                    c.mask[k][l] = (stopped as u32 * P::HasStoppedInStopRegion.bit())
                        | (clear as u32 * P::IntersectionIsClear.bit());
                }
            }
            let before = c.clone();
            let alive = c.slots().alive;
            c.label_priority(&alive);
            let waiting = |k: usize, l: usize| {
                before.alive[k][l].get()
                    && P::HasStoppedInStopRegion.holds(before.mask[k][l])
                    && !before.cleared[k][l].get()
            };
            for k in 0..SLOTS {
                for l in 0..LANES {
                    let tick = |j: usize| before.stop_tick[j][l];
                    let first = waiting(k, l)
                        && (0..SLOTS).all(|j| {
                            j == k
                                || !waiting(j, l)
                                || if j < k {
                                    tick(j) > tick(k)
                                } else {
                                    tick(j) >= tick(k)
                                }
                        });
                    let clear = P::IntersectionIsClear.holds(before.mask[k][l]);
                    assert_eq!(P::HigherPriority.holds(c.mask[k][l]), first, "slot {k} lane {l}");
                    assert_eq!(
                        c.released[k][l].get(),
                        before.released[k][l].get() || (first && clear)
                    );
                }
            }
        }
    }

    /// The eight-lane ego lane labels (the step's) against the scalar ones (option starts'),
    /// lane by lane, over random centres, headings, reference lanes, masks and deaths,
    /// including centres on the lane boundaries.
    #[test]
    fn eight_lane_ego_lane_labels_equal_the_scalar_ones() {
        let p = Params::new(&EngineConfig::default());
        let lay = &p.layout;
        let mut rng = Rng::new(23);
        for _ in 0..5_000 {
            let mut c = Chunk::new();
            for l in 0..LANES {
                c.alive[0][l] = Flag::of(rng.chance(0.9));
                c.cy[0][l] = match rng.below(4) {
                    0 => lay.surface_lat[0][0] + rng.below(5) as f32 * 0.5 * lay.lane_width,
                    _ => rng.range_f32(-1.0, 7.0),
                };
                let theta = rng.range_f32(-0.8, 0.8);
                let (s, co) = sin_cos(theta);
                (c.sin[0][l], c.cos[0][l]) = (s, co);
                c.ref_lane[l] = rng.below(2) as u8;
                c.lane[0][l] = rng.below(2) as u8;
                c.mask[0][l] = rng.below(u32::MAX);
            }
            let mut scalar = c.clone();
            for l in 0..LANES {
                scalar.label_ego_lanes(&p, l);
            }
            c.label_ego_lanes8(&p);
            assert_eq!(c.mask[0], scalar.mask[0]);
            assert_eq!(c.lane[0], scalar.lane[0]);
        }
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
                features: true,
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
                b.step_impl::<false>(ego, &ctx, &mut out_b.chunk(0), &mut spec);
                // Debug prints every f32 in its shortest round-trip form: equal text is equal bits.
                assert_eq!(format!("{a:?}"), format!("{b:?}"), "{auto_reset:?} tick {t}");
                assert_eq!(bits(&mut out_a), bits(&mut out_b), "{auto_reset:?} tick {t}");
            }
        }
    }

    /// The features written outside the step (restores, option starts, lazy refreshes):
    /// dispatched (the AVX2 copy where the CPU has it) and portable agree bit for bit, and
    /// equal the step's own, on chunks of traffic stepped through many states.
    #[test]
    fn dispatched_features_equal_portable_features() {
        let cfg = EngineConfig::default();
        let p = Params::new(&cfg);
        let rules = Rules::new(&cfg.rules.global).unwrap();
        let generator = TrafficScenario::new(ScenarioSet::default().get("full-task").unwrap().clone());
        let ctx = StepCtx {
            p: &p,
            rules: &rules,
            generator: &generator,
            seed: 11,
            auto_reset: AutoReset::NextStep,
            features: true,
        };
        let mut spec = WorldSpec::default();
        let mut a = Chunk::new();
        for l in 0..LANES {
            a.generate(l, 100 + l as u64, 0, &ctx, &mut spec);
        }
        a.start_episodes([true; LANES], &ctx);
        let mut out = crate::world::Outputs::new(LANES);
        let (mut fast, mut portable) = (vec![0.0f32; LANES * FEATURES], vec![0.0f32; LANES * FEATURES]);
        let as_bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for t in 0..400 {
            a.step(EgoControl::Manual, &ctx, &mut out.chunk(0), &mut spec);
            a.write_features_dispatched(&p, &mut fast);
            a.write_features::<false>(&p, &mut portable);
            assert_eq!(as_bits(&fast), as_bits(&portable), "tick {t}");
            assert_eq!(as_bits(&fast), as_bits(out.chunk(0).features), "tick {t}");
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
