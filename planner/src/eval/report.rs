//! Table 1 as text: the console table, `table1.md` and `table1.csv`.

use std::fmt::Write;

use super::run::{TRAPPED_AHEAD_M, TRAPPED_ALONGSIDE_M};
use super::{EvalConfig, RowStats, RunFile, RunHeader};
use crate::mcts::{Leaf, RolloutPick, Score, SearchConfig};

type Rows = [(usize, usize, Result<RowStats, String>)];

fn f1(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.1}")
    } else {
        "-".into()
    }
}

/// The search settings in words, e.g. "one tree, 100 iterations, 10 s horizon, rollouts
/// sampled from the row's prior, no subtree reuse, no early stop, a new tree every 1 s".
pub fn search_words(s: &SearchConfig) -> String {
    let trees = if s.trees == 1 {
        "one tree".to_string()
    } else {
        format!("{} root-parallel trees", s.trees)
    };
    let mut parts = vec![match s.leaf {
        Leaf::Rollout => trees,
        Leaf::Value if s.trees == 1 => {
            "one tree, value leaves where the prior has a Q-function (rollouts elsewhere)".to_string()
        }
        Leaf::Value => {
            format!("value leaves where the prior has a Q-function (one tree), rollouts in {trees} elsewhere")
        }
    }];
    parts.push(format!("{} iterations", s.iterations));
    parts.push(format!("{} s horizon", s.horizon));
    parts.push(
        match s.rollout {
            RolloutPick::Sample => "rollouts sampled from the row's prior",
            RolloutPick::Greedy => "rollouts taking the prior's most likely option",
        }
        .to_string(),
    );
    if s.score == Score::Alphazero {
        parts.push("AlphaZero's score".into());
    }
    parts.push(
        if s.reuse_tree {
            "subtree reuse"
        } else {
            "no subtree reuse"
        }
        .into(),
    );
    parts.push(
        if s.stop_when_decided {
            "early stop"
        } else {
            "no early stop"
        }
        .into(),
    );
    parts.push(if s.reuse_tree {
        format!("replanning every {} s", s.replan_every)
    } else {
        format!("a new tree every {} s", s.replan_every)
    });
    parts.join(", ")
}

/// The table's title line: the protocol, its search settings, the split and its seed, e.g.
/// "Table 1, paper protocol (SPEC 10): one tree, 100 iterations, ...; test split, seed 0".
pub fn title(h: &RunHeader) -> String {
    let what = match h.protocol.as_str() {
        "paper" => "Table 1, paper protocol (SPEC 10)".to_string(),
        "tuned" => "Beyond the paper (tuned protocol)".to_string(),
        other => {
            format!("Beyond the paper ({other} search settings: neither the paper's nor the tuned protocol)")
        }
    };
    format!(
        "{what}: {}; {} split, seed {}",
        search_words(&h.search),
        h.split.name(),
        h.seed
    )
}

/// The meaning of the count columns, under the tables.
const COLUMNS_NOTE: &str = "fail = coll + viol + off-road (SPEC 11); tout = runs that reached the time \
                            limit (time.max_time) without another end: not failures";

fn paper(config: &EvalConfig, e: usize, r: usize) -> Option<[f64; 5]> {
    config.rows[r].paper.get(&config.envs[e].id).copied()
}

fn paper_cells(p: Option<[f64; 5]>) -> [String; 5] {
    match p {
        Some(p) => [
            format!("{}", p[0]),
            format!("{}", p[1]),
            format!("{}", p[2]),
            f1(p[3]),
            f1(p[4]),
        ],
        None => std::array::from_fn(|_| "-".to_string()),
    }
}

fn ours_cells(s: &Result<RowStats, String>) -> [String; 7] {
    match s {
        Ok(s) => [
            s.worlds.to_string(),
            s.violations.to_string(),
            s.collisions.to_string(),
            s.failures.to_string(),
            s.timeouts.to_string(),
            format!("{} [{}, {}]", f1(s.mean_reward), f1(s.ci_low), f1(s.ci_high)),
            f1(s.std_reward),
        ],
        Err(why) => {
            let mut c: [String; 7] = std::array::from_fn(|_| "-".to_string());
            c[5] = format!("not available: {why}");
            c
        }
    }
}

/// The console table: the title line, ours and the paper's side by side, then the failure
/// breakdown.
pub fn console(config: &EvalConfig, header: &RunHeader, rows: &Rows) -> String {
    let mut lines: Vec<[String; 15]> = vec![
        [
            "env",
            "low / high",
            "n",
            "viol",
            "coll",
            "fail",
            "tout",
            "avg reward [95% CI]",
            "std",
            "|",
            "paper viol",
            "coll",
            "fail",
            "avg",
            "std",
        ]
        .map(String::from),
    ];
    for (e, r, s) in rows {
        let o = ours_cells(s);
        let p = paper_cells(paper(config, *e, *r));
        lines.push([
            config.envs[*e].label.clone(),
            config.rows[*r].label.clone(),
            o[0].clone(),
            o[1].clone(),
            o[2].clone(),
            o[3].clone(),
            o[4].clone(),
            o[5].clone(),
            o[6].clone(),
            "|".to_string(),
            p[0].clone(),
            p[1].clone(),
            p[2].clone(),
            p[3].clone(),
            p[4].clone(),
        ]);
    }
    let mut widths = [0usize; 15];
    for l in &lines {
        for (w, c) in widths.iter_mut().zip(l) {
            // An unavailable row's long message does not widen the column.
            if !c.starts_with("not available") {
                *w = (*w).max(c.chars().count());
            }
        }
    }
    let mut out = title(header);
    out.push('\n');
    for l in &lines {
        let mut s = String::new();
        for (i, (c, w)) in l.iter().zip(widths).enumerate() {
            if c.starts_with("not available") {
                s += &format!("{c}  ");
                break;
            }
            if i < 2 {
                s += &format!("{c:<w$}  ")
            } else {
                s += &format!("{c:>w$}  ")
            }
        }
        out += s.trim_end();
        out.push('\n');
    }
    let _ = writeln!(out, "{COLUMNS_NOTE}");
    out += "\nfailures by cause (total failures = collision + violation + off_road; timeouts are not \
            failures; trapped: collisions with the ego trapped, see docs/eval.md)\n";
    let _ = writeln!(
        out,
        "{:<20} {:<22} {:>9} {:>9} {:>8} {:>14} {:>7} {:>7}",
        "env", "low / high", "collision", "violation", "off_road", "total failures", "timeout", "trapped"
    );
    for (e, r, s) in rows {
        if let Ok(s) = s {
            let _ = writeln!(
                out,
                "{:<20} {:<22} {:>9} {:>9} {:>8} {:>14} {:>7} {:>7}",
                config.envs[*e].label,
                config.rows[*r].label,
                s.collisions,
                s.violations,
                s.off_road,
                s.failures,
                s.timeouts,
                s.trapped
            );
        }
    }
    out
}

/// `table1.md`.
pub fn markdown(config: &EvalConfig, run: &RunFile, rows: &Rows) -> String {
    let h = &run.header;
    let heading = match h.protocol.as_str() {
        "paper" => "Table 1, paper protocol",
        _ => "Beyond the paper",
    };
    let mut out = format!("# {heading}\n\n{}\n\n", title(h));
    let _ = writeln!(
        out,
        "{} worlds per environment ({} split, seed {}); protocol {}. {COLUMNS_NOTE}. Mean reward with a \
         percentile-bootstrap 95% interval ({} resamples, seed {}); std is the sample standard deviation. \
         Paper: Paxton et al. (IROS 2017), Table 1 (one tree of 100 iterations with rollouts).\n",
        h.worlds,
        h.split.name(),
        h.seed,
        h.protocol,
        config.bootstrap_resamples,
        config.bootstrap_seed
    );
    out += "| env | low / high | n | viol | coll | fail | tout | avg reward [95% CI] | std | paper viol | paper coll | paper fail | paper avg | paper std |\n";
    out += "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
    for (e, r, s) in rows {
        let o = ours_cells(s);
        let p = paper_cells(paper(config, *e, *r));
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} |",
            config.envs[*e].label,
            config.rows[*r].label,
            o.join(" | ").replace('\n', " "),
            p.join(" | ")
        );
    }
    out += "\n## Failures by cause\n\n";
    let _ = writeln!(
        out,
        "Trapped: a collision where, at the colliding tick, the stopped car is 0-{TRAPPED_AHEAD_M} m ahead of the \
         ego (centre to centre) and a moving car in the other lane is within {TRAPPED_ALONGSIDE_M} m of the ego \
         along the road. Total failures = collision + violation + off_road; a timeout is not a failure.\n"
    );
    out += "| env | low / high | collision | violation | off_road | total failures | timeout (not a failure) | trapped (of the collisions) |\n";
    out += "|---|---|---:|---:|---:|---:|---:|---:|\n";
    for (e, r, s) in rows {
        if let Ok(s) = s {
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} | {} |",
                config.envs[*e].label,
                config.rows[*r].label,
                s.collisions,
                s.violations,
                s.off_road,
                s.failures,
                s.timeouts,
                s.trapped
            );
        }
    }
    out += &failure_list(config, run);
    out
}

/// Rows with at most this many failures in an environment get them listed world by world.
pub const LISTED_FAILURES: usize = 12;

/// `table1.md`'s "Failures, world by world": for every (env, row) with 1 to
/// `LISTED_FAILURES` failures, each failing world's start, end and executed options.
fn failure_list(config: &EvalConfig, run: &RunFile) -> String {
    let mut out = format!(
        "\n## Failures, world by world\n\nEvery failure of each row with at most {LISTED_FAILURES} in an environment: \
         the world at reset (ego centre x, m, speed, m/s, lane; the stopped car's centre x; moving cars in the \
         ego's lane / the other lane / on the cross road), how and when it ended, and the options executed \
         (one letter each, the options' letters). Rule 0 is the stop rule, rule 1 the priority rule \
         (`[rules] global` in configs/engine.toml).\n\n"
    );
    for env in &config.envs {
        for row in &config.rows {
            let failed: Vec<&super::WorldOutcome> = run
                .outcomes
                .iter()
                .filter(|o| o.env == env.id && o.row == row.id)
                .filter(|o| o.is_failure())
                .collect();
            if failed.is_empty() || failed.len() > LISTED_FAILURES {
                continue;
            }
            let _ = writeln!(out, "**{} / {}**\n", env.label, row.label);
            for o in failed {
                let st = &o.start;
                let car = st.stopped_car_x.map_or("none".to_string(), |x| format!("{x:.1}"));
                let why = match o.reason.as_str() {
                    "collision" => format!(
                        "collision with {}{}",
                        o.hit.as_deref().unwrap_or("?"),
                        if o.trapped == Some(true) { " (trapped)" } else { "" }
                    ),
                    "violation" => format!("violation of {}", o.violated.as_deref().unwrap_or("?")),
                    r => r.to_string(),
                };
                let letters = &o.option_letters;
                let _ = writeln!(
                    out,
                    "- world {}: ego x {:.1}, v {:.1}, lane {}; stopped car {car}; traffic {}/{}/{}. {why} at {:.1} s{}",
                    o.world,
                    st.ego_x,
                    st.ego_v,
                    st.ego_lane,
                    st.traffic_same_lane,
                    st.traffic_other_lane,
                    st.traffic_cross,
                    o.time_s,
                    if letters.is_empty() {
                        String::new()
                    } else {
                        format!("; options {letters}")
                    }
                );
            }
            out.push('\n');
        }
    }
    out
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// `table1.csv`: one line per (env, row).
pub fn csv(config: &EvalConfig, rows: &Rows) -> String {
    let mut out = String::from(
        "env,row,label,status,worlds,violations,collisions,off_road,timeouts,failures,trapped,avg_reward,ci_low,ci_high,std_reward,\
         paper_violations,paper_collisions,paper_failures,paper_avg_reward,paper_std_reward\n",
    );
    for (e, r, s) in rows {
        let mut f: Vec<String> = vec![
            config.envs[*e].id.clone(),
            config.rows[*r].id.clone(),
            csv_field(&config.rows[*r].label),
        ];
        match s {
            Ok(s) => {
                f.push("ok".into());
                for v in [
                    s.worlds,
                    s.violations,
                    s.collisions,
                    s.off_road,
                    s.timeouts,
                    s.failures,
                    s.trapped,
                ] {
                    f.push(v.to_string());
                }
                for v in [s.mean_reward, s.ci_low, s.ci_high, s.std_reward] {
                    f.push(format!("{v:.3}"));
                }
            }
            Err(why) => {
                f.push(csv_field(&format!("not available: {why}")));
                f.extend(std::iter::repeat_n(String::new(), 11));
            }
        }
        match paper(config, *e, *r) {
            Some(p) => f.extend(p.iter().map(|v| v.to_string())),
            None => f.extend(std::iter::repeat_n(String::new(), 5)),
        }
        out += &f.join(",");
        out.push('\n');
    }
    out
}
