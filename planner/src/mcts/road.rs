//! The road world as the search's environment: one world per tree in a small `WorldBatch`,
//! options run in lockstep, one batched (SIMD) world step per tick for all the group's trees.

use std::sync::Arc;

use tamp_engine::rng::Rng;
use tamp_engine::world::EngineError;
use tamp_engine::{AutoReset, EngineConfig, LANES, ScenarioSet, TrafficScenario, WorldBatch, WorldSnapshot};

use super::prior::PriorSource;
use super::search::{BatchEnv, Expansion, Job, RolloutPick};
use crate::options::{EgoObs, MAX_OPTIONS, OptionSet};

/// Options of a set that may start in world `w` of `batch`, as a bit mask.
pub fn allowed_options(options: &OptionSet, batch: &WorldBatch, w: usize) -> u8 {
    let obs = EgoObs::of(batch, w);
    let mut mask = 0u8;
    for (o, opt) in options.options.iter().enumerate().take(MAX_OPTIONS) {
        if opt.can_start(&obs) {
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

/// The search environment over road worlds.
pub struct RoadEnv {
    batch: WorldBatch,
    options: OptionSet,
    formulas: Vec<Option<u8>>,
    prior: Arc<dyn PriorSource>,
    /// Ticks an option runs in rollouts.
    option_ticks: u32,
    controls: Vec<[f32; 2]>,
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
        Ok(RoadEnv {
            batch,
            options,
            formulas,
            prior,
            option_ticks,
            controls: vec![[0.0; 2]; lanes],
        })
    }

    fn prior_at(&self, w: usize) -> ([f32; MAX_OPTIONS], u8) {
        let allowed = allowed_options(&self.options, &self.batch, w);
        let mut p = [0.0; MAX_OPTIONS];
        self.prior.prior(&EgoObs::of(&self.batch, w), allowed, &mut p);
        (p, allowed)
    }

    /// Starts `option[l]` in every lane where `which[l]` (one feature rewrite for all).
    fn start_all(&mut self, option: &[Option<usize>; LANES], which: &[bool; LANES]) {
        let formulas = &self.formulas;
        self.batch.begin_options(
            (0..LANES).filter_map(|l| option[l].filter(|_| which[l]).map(|o| (l, formulas[o]))),
        );
    }

    /// Controls of every lane: its option's policy where `option[l]` is set, zero elsewhere.
    fn act(&mut self, option: &[Option<usize>; LANES]) {
        for l in 0..self.controls.len() {
            self.controls[l] = match option[l] {
                Some(o) => self.options.options[o].act(&EgoObs::of(&self.batch, l)),
                None => [0.0, 0.0],
            };
        }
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

    fn evaluate(&mut self, snapshot: &WorldSnapshot) -> ([f32; MAX_OPTIONS], u8) {
        self.batch.restore(0, snapshot);
        self.prior_at(0)
    }

    fn expand(
        &mut self,
        jobs: &[Option<Job<'_, WorldSnapshot>>],
        max_ticks: u32,
        out: &mut [Option<Expansion<WorldSnapshot>>],
    ) {
        let mut running: [Option<usize>; LANES] = [None; LANES];
        let mut reward = [0.0f32; LANES];
        let mut ticks = [0u32; LANES];
        self.batch.restore_many(
            jobs.iter()
                .enumerate()
                .filter_map(|(l, j)| j.as_ref().map(|j| (l, j.snapshot))),
        );
        let formulas = &self.formulas;
        self.batch.begin_options(
            jobs.iter()
                .enumerate()
                .filter_map(|(l, j)| j.as_ref().map(|j| (l, formulas[j.option]))),
        );
        for (l, job) in jobs.iter().enumerate() {
            if let Some(job) = job {
                running[l] = Some(job.option);
            }
        }
        for _ in 0..max_ticks {
            if running.iter().all(Option::is_none) {
                break;
            }
            self.act(&running);
            self.batch.step_serial(Some(&self.controls));
            for l in 0..self.controls.len() {
                let Some(o) = running[l] else { continue };
                reward[l] += self.batch.rewards()[l];
                ticks[l] += 1;
                let status = self.batch.status(l);
                let ended = status.done || self.options.options[o].goal(&EgoObs::of(&self.batch, l));
                if ended {
                    out[l] = Some(self.finish(l, reward[l], ticks[l]));
                    running[l] = None;
                }
            }
        }
        for l in 0..self.controls.len() {
            if running[l].is_some() {
                out[l] = Some(self.finish(l, reward[l], ticks[l]));
            }
        }
    }

    fn leaf_values(&mut self, jobs: &[Option<(&WorldSnapshot, u32)>], out: &mut [f32]) -> bool {
        self.values(jobs, out)
    }

    fn rollout(
        &mut self,
        jobs: &[Option<(&WorldSnapshot, u32)>],
        pick: RolloutPick,
        rngs: &mut [Rng],
        out: &mut [f32],
    ) {
        let mut running: [Option<usize>; LANES] = [None; LANES];
        let mut left = [0u32; LANES];
        let mut in_option = [0u32; LANES];
        self.batch.restore_many(
            jobs.iter()
                .enumerate()
                .filter_map(|(l, j)| j.map(|(s, _)| (l, s))),
        );
        for (l, job) in jobs.iter().enumerate() {
            if let Some((_, ticks_left)) = job {
                let (p, allowed) = self.prior_at(l);
                running[l] = Some(pick_option(&p, allowed, pick, &mut rngs[l]));
                left[l] = *ticks_left;
                out[l] = 0.0;
            }
        }
        self.start_all(&running, &[true; LANES]);
        while running.iter().any(Option::is_some) {
            self.act(&running);
            self.batch.step_serial(Some(&self.controls));
            let mut restart = [false; LANES];
            for l in 0..self.controls.len() {
                let Some(o) = running[l] else { continue };
                out[l] += self.batch.rewards()[l];
                left[l] -= 1;
                in_option[l] += 1;
                if self.batch.status(l).done || left[l] == 0 {
                    running[l] = None;
                } else if in_option[l] >= self.option_ticks
                    || self.options.options[o].goal(&EgoObs::of(&self.batch, l))
                {
                    let (p, allowed) = self.prior_at(l);
                    running[l] = Some(pick_option(&p, allowed, pick, &mut rngs[l]));
                    restart[l] = true;
                    in_option[l] = 0;
                }
            }
            if restart.contains(&true) {
                self.start_all(&running, &restart);
            }
        }
    }
}

impl RoadEnv {
    /// `BatchEnv::leaf_values` for the road: the prior's value estimate of each lane's state.
    fn values(&mut self, jobs: &[Option<(&WorldSnapshot, u32)>], out: &mut [f32]) -> bool {
        self.batch.restore_many(
            jobs.iter()
                .enumerate()
                .filter_map(|(l, j)| j.map(|(s, _)| (l, s))),
        );
        for (l, job) in jobs.iter().enumerate() {
            if job.is_some() {
                let allowed = allowed_options(&self.options, &self.batch, l);
                match self.prior.value(&EgoObs::of(&self.batch, l), allowed) {
                    Some(v) => out[l] = v,
                    None => return false,
                }
            }
        }
        true
    }

    fn finish(&self, l: usize, reward: f32, ticks: u32) -> Expansion<WorldSnapshot> {
        let status = self.batch.status(l);
        let terminal = if status.done { status.reason as u8 } else { 0 };
        let (prior, allowed) = if status.done {
            ([0.0; MAX_OPTIONS], 0)
        } else {
            self.prior_at(l)
        };
        Expansion {
            snapshot: self.batch.snapshot(l),
            reward,
            ticks,
            terminal,
            prior,
            allowed,
        }
    }
}
