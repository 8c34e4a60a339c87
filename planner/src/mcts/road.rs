//! The road world as the search's environment: one world per tree in a small `WorldBatch`,
//! options run in lockstep, one batched (SIMD) world step per tick for all the group's trees.

use std::sync::Arc;

use tamp_engine::rng::Rng;
use tamp_engine::world::EngineError;
use tamp_engine::{AutoReset, EngineConfig, LANES, ScenarioSet, TrafficScenario, WorldBatch, WorldSnapshot};

use super::prior::PriorSource;
use super::search::{BatchEnv, Expansion, Finished, RolloutPick};
use crate::options::{EgoObs, MAX_OPTIONS, OptionSet, reached_goal};

/// Options of a set that may start in world `w` of `batch`, as a bit mask.
pub fn allowed_options(options: &OptionSet, batch: &WorldBatch, w: usize) -> u8 {
    allowed_at(options, &EgoObs::of(batch, w))
}

/// Options of a set that may start where the ego sees `obs`, as a bit mask.
fn allowed_at(options: &OptionSet, obs: &EgoObs) -> u8 {
    let mut mask = 0u8;
    for (o, opt) in options.options.iter().enumerate().take(MAX_OPTIONS) {
        if opt.can_start(obs) {
            mask |= 1 << o;
        }
    }
    mask
}

/// Picks an option from a prior: its argmax, or a sample.
pub fn pick_option(prior: &[f32; MAX_OPTIONS], allowed: u8, pick: RolloutPick, rng: &mut Rng) -> usize {
    match pick {
        RolloutPick::Greedy => {
            let mut best = None;
            for o in 0..MAX_OPTIONS {
                if allowed & (1 << o) != 0 && best.is_none_or(|b: usize| prior[o] > prior[b]) {
                    best = Some(o);
                }
            }
            best.unwrap_or(0)
        }
        RolloutPick::Sample => {
            let u = rng.unit_f32();
            let mut acc = 0.0;
            let mut last = 0;
            for o in 0..MAX_OPTIONS {
                if allowed & (1 << o) != 0 {
                    acc += prior[o];
                    last = o;
                    if u < acc {
                        return o;
                    }
                }
            }
            last
        }
    }
}

/// A lane's work in the search environment.
#[derive(Clone, Copy, Debug)]
enum Work {
    Idle,
    /// Running `option`; the expansion ends at its termination or after `max_ticks`.
    Expand {
        option: usize,
        max_ticks: u32,
    },
    /// Following the high-level policy: `option` has run `in_option` ticks, `left` remain.
    Rollout {
        option: usize,
        left: u32,
        in_option: u32,
    },
}

impl Work {
    fn option(self) -> Option<usize> {
        match self {
            Work::Idle => None,
            Work::Expand { option, .. } | Work::Rollout { option, .. } => Some(option),
        }
    }
}

/// The search environment over road worlds.
pub struct RoadEnv {
    batch: WorldBatch,
    options: OptionSet,
    formulas: Vec<Option<u8>>,
    prior: Arc<dyn PriorSource>,
    /// Ticks an option runs in rollouts.
    option_ticks: u32,
    controls: Vec<[f32; 2]>,
    /// Per lane: its work, the reward and ticks of that work so far.
    work: [Work; LANES],
    reward: [f32; LANES],
    ticks: [u32; LANES],
    /// Restores and option starts to apply before the next tick (one feature rewrite).
    restore: [bool; LANES],
    snapshots: Vec<WorldSnapshot>,
    begin: [Option<Option<u8>>; LANES],
}

impl RoadEnv {
    pub fn new(
        cfg: &EngineConfig,
        options: OptionSet,
        prior: Arc<dyn PriorSource>,
        lanes: usize,
        option_ticks: u32,
    ) -> Result<RoadEnv, EngineError> {
        assert!(lanes > 0 && lanes <= LANES);
        // The generator is never used (worlds are restored from snapshots) but a batch needs one.
        let any = ScenarioSet::default()
            .get("no-stopped-car")
            .cloned()
            .expect("embedded scenario");
        let mut batch = WorldBatch::new(
            cfg,
            Arc::new(TrafficScenario::new(any)),
            lanes,
            0,
            AutoReset::Disabled,
        )?;
        let formulas = options.register(&mut batch)?;
        // Where no option reads the features the steps skip them; the prior's reads
        // refresh them (`prior_at`, `leaf_value`). Same searches either way (tested).
        batch.set_lazy_features(!options.options.iter().any(|o| o.reads_features()));
        let blank = batch.snapshot(0);
        Ok(RoadEnv {
            batch,
            options,
            formulas,
            prior,
            option_ticks,
            controls: vec![[0.0; 2]; lanes],
            work: [Work::Idle; LANES],
            reward: [0.0; LANES],
            ticks: [0; LANES],
            restore: [false; LANES],
            snapshots: vec![blank; lanes],
            begin: [None; LANES],
        })
    }

    fn prior_at(&mut self, w: usize) -> ([f32; MAX_OPTIONS], u8) {
        self.prior_features(w);
        let obs = EgoObs::of(&self.batch, w);
        let allowed = allowed_at(&self.options, &obs);
        let mut p = [0.0; MAX_OPTIONS];
        self.prior.prior(&obs, allowed, &mut p);
        (p, allowed)
    }

    /// World `w`'s features brought up to date where the prior reads them (lazy features).
    fn prior_features(&mut self, w: usize) {
        if self.prior.reads_features() {
            self.batch.refresh_features(w);
        }
    }

    /// Lane `l` picks its next rollout option at its current state (started before the next tick).
    fn pick_next(&mut self, l: usize, pick: RolloutPick, rng: &mut Rng) -> usize {
        let (p, allowed) = self.prior_at(l);
        let o = pick_option(&p, allowed, pick, rng);
        self.begin[l] = Some(self.formulas[o]);
        o
    }

    /// The pending restores and option starts, with one feature rewrite.
    fn apply_pending(&mut self) {
        let n = self.controls.len();
        if !self.restore[..n].contains(&true) && self.begin[..n].iter().all(Option::is_none) {
            return;
        }
        let (restore, snapshots, begin) = (&mut self.restore, &self.snapshots, &mut self.begin);
        self.batch.restore_and_begin(
            (0..n)
                .filter(|&l| std::mem::take(&mut restore[l]))
                .map(|l| (l, &snapshots[l])),
            (0..n).filter_map(|l| begin[l].take().map(|f| (l, f))),
        );
    }

    /// Controls of every lane: its option's policy where it has work, zero elsewhere.
    fn act(&mut self) {
        for l in 0..self.controls.len() {
            self.controls[l] = match self.work[l].option() {
                Some(o) => self.options.options[o].act(&EgoObs::of(&self.batch, l)),
                None => [0.0, 0.0],
            };
        }
    }

    /// Whether lane `l`'s option `o` has reached its goal.
    fn at_goal(&self, l: usize, o: usize) -> bool {
        reached_goal(self.options.options[o].as_ref(), &self.batch, l)
    }
}

impl BatchEnv for RoadEnv {
    type Snap = WorldSnapshot;

    fn lanes(&self) -> usize {
        self.batch.len()
    }

    fn dt(&self) -> f32 {
        self.batch.config().time.dt
    }

    fn evaluate(&mut self, l: usize, snapshot: &WorldSnapshot) -> ([f32; MAX_OPTIONS], u8) {
        self.batch.restore(l, snapshot);
        self.prior_at(l)
    }

    fn start_expansion(&mut self, l: usize, snapshot: &WorldSnapshot, option: usize, max_ticks: u32) {
        self.snapshots[l].clone_from(snapshot);
        self.restore[l] = true;
        self.begin[l] = Some(self.formulas[option]);
        self.work[l] = Work::Expand { option, max_ticks };
        self.reward[l] = 0.0;
        self.ticks[l] = 0;
    }

    fn start_rollout(&mut self, l: usize, ticks: u32, pick: RolloutPick, rng: &mut Rng) {
        let option = self.pick_next(l, pick, rng);
        self.work[l] = Work::Rollout {
            option,
            left: ticks,
            in_option: 0,
        };
        self.reward[l] = 0.0;
        self.ticks[l] = 0;
    }

    fn leaf_value(&mut self, l: usize) -> Option<f32> {
        self.prior_features(l);
        let obs = EgoObs::of(&self.batch, l);
        self.prior.value(&obs, allowed_at(&self.options, &obs))
    }

    fn stop(&mut self) {
        self.work = [Work::Idle; LANES];
        self.restore = [false; LANES];
        self.begin = [None; LANES];
    }

    fn stop_lane(&mut self, l: usize) {
        self.work[l] = Work::Idle;
        self.restore[l] = false;
        self.begin[l] = None;
    }

    fn tick(&mut self, pick: RolloutPick, rngs: &mut [Rng], done: &mut [Option<Finished<WorldSnapshot>>]) {
        self.apply_pending();
        self.act();
        self.batch.step_serial(Some(&self.controls));
        for l in 0..self.controls.len() {
            let work = self.work[l];
            let Some(option) = work.option() else { continue };
            self.reward[l] += self.batch.rewards()[l];
            self.ticks[l] += 1;
            let ended = self.batch.status(l).done;
            self.work[l] = match work {
                Work::Idle => Work::Idle,
                Work::Expand { max_ticks, .. } => {
                    if ended || self.ticks[l] >= max_ticks || self.at_goal(l, option) {
                        done[l] = Some(Finished::Expanded(self.finish(l)));
                        Work::Idle
                    } else {
                        work
                    }
                }
                Work::Rollout { left, in_option, .. } => {
                    let (left, in_option) = (left - 1, in_option + 1);
                    if ended || left == 0 {
                        done[l] = Some(Finished::RolledOut(self.reward[l]));
                        Work::Idle
                    } else if in_option >= self.option_ticks || self.at_goal(l, option) {
                        Work::Rollout {
                            option: self.pick_next(l, pick, &mut rngs[l]),
                            left,
                            in_option: 0,
                        }
                    } else {
                        Work::Rollout {
                            option,
                            left,
                            in_option,
                        }
                    }
                }
            };
        }
    }
}

impl RoadEnv {
    /// Lane `l`'s expansion result at its current state.
    fn finish(&mut self, l: usize) -> Expansion<WorldSnapshot> {
        let status = self.batch.status(l);
        let terminal = if status.done { status.reason as u8 } else { 0 };
        let (prior, allowed) = if status.done {
            ([0.0; MAX_OPTIONS], 0)
        } else {
            self.prior_at(l)
        };
        Expansion {
            snapshot: self.batch.snapshot(l),
            reward: self.reward[l],
            ticks: self.ticks[l],
            terminal,
            prior,
            allowed,
        }
    }
}
