//! Compile-time stress on random depth-6 formulas over 4 propositions (ignored by default;
//! run with `cargo test --release -p tamp-engine --test ltl_stress -- --ignored --nocapture`).

use std::time::{Duration, Instant};

use tamp_engine::ltl::{LtlError, Monitor};

fn random_formula(seed: &mut u64, depth: usize) -> String {
    let mut next = || {
        *seed ^= *seed << 13;
        *seed ^= *seed >> 7;
        *seed ^= *seed << 17;
        *seed
    };
    if depth == 0 || next() % 6 == 0 {
        return ["a", "b", "c", "d"][(next() % 4) as usize].to_string();
    }
    let k = next() % 13;
    match k {
        0..=3 => format!(
            "{}({})",
            ["!", "X", "F", "G"][k as usize],
            random_formula(seed, depth - 1)
        ),
        _ => {
            let op = ["&", "|", "xor", "->", "<->", "U", "R", "W", "M"][(k - 4) as usize];
            let a = random_formula(seed, depth - 1);
            format!("({a}) {op} ({})", random_formula(seed, depth - 1))
        }
    }
}

#[test]
#[ignore = "stress statistics, slow in debug"]
fn depth_six_four_props_compile_or_fail_fast() {
    let mut seed = 0x1234_5678_9abc_def1u64;
    let (mut ok, mut budget, mut worst, mut worst_src) = (0, 0, Duration::ZERO, String::new());
    let mut states = Vec::new();
    let n: usize = std::env::var("LTL_STRESS_N")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300);
    for _ in 0..n {
        let src = random_formula(&mut seed, 6);
        let t = Instant::now();
        match Monitor::compile(&src) {
            Ok(m) => {
                ok += 1;
                states.push(m.num_states());
            }
            Err(LtlError::Budget { .. } | LtlError::TooManyStates { .. }) => budget += 1,
            Err(e) => panic!("{src}: {e}"),
        }
        let dt = t.elapsed();
        if dt > worst {
            worst = dt;
            worst_src = src;
        }
    }
    states.sort_unstable();
    eprintln!("ok {ok}, budget {budget}, worst {worst:?} for {worst_src}");
    eprintln!(
        "median states {}, max {}",
        states[states.len() / 2],
        states.last().copied().unwrap_or(0)
    );
    assert!(worst < Duration::from_secs(20));
}
