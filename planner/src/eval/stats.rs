//! Table 1 statistics of one (environment, row): counts by cause, mean and standard
//! deviation of the reward, and a seeded percentile-bootstrap interval for the mean.

use serde::Serialize;
use tamp_engine::rng::Rng;

use super::WorldOutcome;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RowStats {
    pub worlds: usize,
    pub goals: usize,
    pub violations: usize,
    pub collisions: usize,
    pub off_road: usize,
    /// Runs that reached the time limit without another end: not failures (SPEC 11).
    pub timeouts: usize,
    /// Collisions + violations + off-road ends (SPEC 11: the paper's "failures"; a timeout
    /// is not one).
    pub failures: usize,
    /// Collisions where the ego was trapped (see `run::trapped`).
    pub trapped: usize,
    pub mean_reward: f64,
    /// Sample standard deviation (n - 1 denominator; 0 for one world).
    pub std_reward: f64,
    /// Percentile-bootstrap 95% interval of the mean reward.
    pub ci_low: f64,
    pub ci_high: f64,
}

/// 64-bit FNV-1a: a stable hash for seeds and fingerprints.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Statistics of `outcomes` (one row of one environment, in world order). The bootstrap
/// stream is seeded by `seed` and the (env, row) ids, so it does not depend on which other
/// rows ran.
pub fn row_stats(outcomes: &[&WorldOutcome], resamples: usize, seed: u64, env: &str, row: &str) -> RowStats {
    let n = outcomes.len();
    let count = |r: &str| outcomes.iter().filter(|o| o.reason == r).count();
    let rewards: Vec<f64> = outcomes.iter().map(|o| f64::from(o.reward)).collect();
    let mean = if n > 0 {
        rewards.iter().sum::<f64>() / n as f64
    } else {
        f64::NAN
    };
    let std = match n {
        0 => f64::NAN,
        1 => 0.0,
        _ => (rewards.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt(),
    };
    let (ci_low, ci_high) = bootstrap(
        &rewards,
        resamples,
        seed ^ fnv1a(format!("{env}/{row}").as_bytes()),
    );
    let (violations, collisions, off_road) = (count("violation"), count("collision"), count("off_road"));
    RowStats {
        worlds: n,
        goals: count("goal"),
        violations,
        collisions,
        off_road,
        timeouts: count("timeout"),
        failures: violations + collisions + off_road,
        trapped: outcomes.iter().filter(|o| o.trapped == Some(true)).count(),
        mean_reward: mean,
        std_reward: std,
        ci_low,
        ci_high,
    }
}

/// Percentile bootstrap 95% interval of the mean of `x`.
pub fn bootstrap(x: &[f64], resamples: usize, seed: u64) -> (f64, f64) {
    let n = x.len();
    if n == 0 || resamples == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = Rng::new(seed);
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| {
            (0..n)
                .map(|_| x[(rng.next_u64() % n as u64) as usize])
                .sum::<f64>()
                / n as f64
        })
        .collect();
    means.sort_by(f64::total_cmp);
    let at = |q: f64| means[((q * resamples as f64).floor() as usize).min(resamples - 1)];
    (at(0.025), at(0.975))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(world: u64, reason: &str, reward: f32) -> WorldOutcome {
        WorldOutcome {
            env: "e".into(),
            row: "r".into(),
            world,
            seed: 0,
            reason: reason.into(),
            ticks: 10,
            time_s: 1.0,
            reward,
            trapped: (reason == "collision").then_some(world.is_multiple_of(2)),
            start: crate::eval::WorldStart {
                ego_x: 5.0,
                ego_v: 8.0,
                ego_lane: 0,
                stopped_car_x: None,
                traffic_same_lane: 0,
                traffic_other_lane: 0,
                traffic_cross: 0,
            },
            hit: (reason == "collision").then(|| "traffic".to_string()),
            violated: (reason == "violation").then(|| "rule 0".to_string()),
            options: vec![],
            option_letters: String::new(),
        }
    }

    #[test]
    fn failures_are_collisions_violations_and_off_road_not_timeouts() {
        let reasons = [
            "goal",
            "timeout",
            "collision",
            "violation",
            "off_road",
            "timeout",
            "collision",
            "goal",
            "timeout",
        ];
        let o: Vec<WorldOutcome> = reasons
            .iter()
            .enumerate()
            .map(|(i, r)| outcome(i as u64, r, i as f32))
            .collect();
        let refs: Vec<&WorldOutcome> = o.iter().collect();
        let s = row_stats(&refs, 100, 1, "e", "r");
        assert_eq!(s.worlds, 9);
        assert_eq!((s.goals, s.timeouts), (2, 3));
        assert_eq!((s.collisions, s.violations, s.off_road), (2, 1, 1));
        assert_eq!(s.failures, s.collisions + s.violations + s.off_road);
        assert_eq!(s.failures, 4, "a timeout is not a failure");
        // The per-world predicate (the failure lists of table1.md) agrees with the counts.
        assert_eq!(o.iter().filter(|x| x.is_failure()).count(), s.failures);
        assert_eq!(s.goals + s.failures + s.timeouts, s.worlds);
        // Trapped counts collisions only (worlds 2 and 6 collided, both even).
        assert_eq!(s.trapped, 2);
    }

    #[test]
    fn a_row_of_timeouts_has_no_failures() {
        let o: Vec<WorldOutcome> = (0..5).map(|i| outcome(i, "timeout", -10.0)).collect();
        let refs: Vec<&WorldOutcome> = o.iter().collect();
        let s = row_stats(&refs, 100, 1, "e", "r");
        assert_eq!((s.failures, s.timeouts, s.goals), (0, 5, 0));
        assert_eq!(s.mean_reward, -10.0);
    }

    #[test]
    fn bootstrap_brackets_the_mean_and_is_seeded() {
        let x: Vec<f64> = (0..50).map(|i| i as f64).collect();
        let (lo, hi) = bootstrap(&x, 2000, 3);
        assert!(lo < 24.5 && 24.5 < hi && hi - lo < 20.0, "{lo} {hi}");
        assert_eq!(bootstrap(&x, 2000, 3), (lo, hi));
        assert_eq!(bootstrap(&[5.0], 100, 1), (5.0, 5.0));
    }
}
