//! Property tests: verdict monotonicity, batch/scalar agreement, printer round trip, HOA shape.

use proptest::prelude::*;
use tamp_engine::ltl::{BoundMonitor, Monitor, Verdict, parse};

/// Random formula text over `a b c` (depth <= 5), fully parenthesised.
fn formula() -> impl Strategy<Value = String> {
    let leaf = prop::sample::select(vec!["a", "b", "c", "true", "false"]).prop_map(str::to_string);
    leaf.prop_recursive(5, 64, 2, |inner| {
        prop_oneof![
            (prop::sample::select(vec!["!", "X", "F", "G"]), inner.clone())
                .prop_map(|(op, a)| format!("{op}({a})")),
            (
                inner.clone(),
                prop::sample::select(vec!["&", "|", "xor", "->", "<->", "U", "R", "W", "M"]),
                inner
            )
                .prop_map(|(a, op, b)| format!("({a}) {op} ({b})")),
        ]
    })
}

const PAPER: [&str; 3] = [
    "G (in_stop_region -> (in_stop_region U has_stopped_in_stop_region))",
    "G ((in_intersection -> intersection_is_clear) & (!in_intersection U higher_priority))",
    "G (has_stopped_in_stop_region -> (in_stop_region | in_intersection))",
];

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    /// LTL3 verdicts are final: once accept or reject, every longer prefix has the same one.
    #[test]
    fn verdict_is_monotone(src in formula(), trace in prop::collection::vec(0u32..8, 0..40)) {
        let m = Monitor::compile(&src).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut decided: Option<Verdict> = None;
        let mut s = m.initial();
        let first = m.verdict(s);
        if first != Verdict::Undecided { decided = Some(first); }
        for &l in &trace {
            s = m.step(s, l);
            let v = m.verdict(s);
            if let Some(d) = decided { prop_assert_eq!(v, d, "{} on {:?}", src, trace); }
            if v != Verdict::Undecided { decided = Some(v); }
        }
    }

    /// Letter bits above the formula's propositions do not change the step.
    #[test]
    fn high_letter_bits_are_ignored(src in formula(), l in any::<u32>()) {
        let m = Monitor::compile(&src).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let low = l & (m.num_letters() as u32 - 1);
        for s in 0..m.num_states() as u8 {
            prop_assert_eq!(m.step(s, l), m.step(s, low));
        }
    }

    /// Display prints a formula that parses back to the same tree.
    #[test]
    fn display_round_trips(src in formula()) {
        let f = parse(&src).map_err(|e| TestCaseError::fail(e.to_string()))?;
        prop_assert_eq!(parse(&f.to_string()).ok(), Some(f));
    }

    /// The batch step equals the scalar step, world by world, over many ticks.
    #[test]
    fn step_batch_matches_step_mask(which in 0usize..3, ticks in prop::collection::vec(prop::collection::vec(0u32..2048, 17), 1..20)) {
        let b = BoundMonitor::compile(PAPER[which]).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut batch = vec![b.initial(); 17];
        let mut scalar = batch.clone();
        for masks in &ticks {
            b.step_batch(&mut batch, masks);
            for (s, &m) in scalar.iter_mut().zip(masks) { *s = b.step_mask(*s, m); }
            prop_assert_eq!(&batch, &scalar);
            for &s in &batch { prop_assert_eq!(b.is_reject(s), b.verdict(s) == Verdict::Reject); }
        }
    }

    /// HOA output: one `State:` per state, names are verdicts, every state has edges.
    #[test]
    fn hoa_has_every_state(src in formula()) {
        let m = Monitor::compile(&src).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let hoa = m.to_hoa();
        prop_assert!(hoa.starts_with("HOA: v1\n"));
        prop_assert!(hoa.ends_with("--END--\n"));
        let header = format!("States: {}\n", m.num_states());
        prop_assert!(hoa.contains(&header));
        for s in 0..m.num_states() as u8 {
            let line = format!("State: {} \"{}\"", s, m.verdict(s));
            prop_assert!(hoa.contains(&line), "{}", hoa);
        }
    }
}

/// Evaluates an HOA label (`t`, or `|`-separated cubes of `&`-joined `i`/`!i`) on a letter.
fn label_holds(label: &str, letter: u32) -> bool {
    label.split('|').any(|cube| {
        let cube = cube.trim();
        cube == "t"
            || cube.split('&').all(|lit| {
                let lit = lit.trim();
                let (neg, idx) = lit.strip_prefix('!').map_or((false, lit), |r| (true, r));
                let bit = letter >> idx.parse::<u32>().expect("AP index") & 1 == 1;
                bit != neg
            })
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Reading the HOA edges back gives exactly the monitor's deterministic transition table.
    #[test]
    fn hoa_edges_are_the_table(src in formula()) {
        let m = Monitor::compile(&src).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let hoa = m.to_hoa();
        let body = hoa.split("--BODY--\n").nth(1).unwrap_or_default();
        let mut edges: Vec<Vec<(String, u8)>> = Vec::new();
        for line in body.lines() {
            if line.starts_with("State:") {
                edges.push(Vec::new());
            } else if let Some(rest) = line.strip_prefix('[') {
                let (label, dest) = rest.split_once("] ").expect("edge line");
                edges.last_mut().expect("edge after State:").push((label.to_string(), dest.parse().expect("dest")));
            }
        }
        prop_assert_eq!(edges.len(), m.num_states());
        for (s, es) in edges.iter().enumerate() {
            for l in 0..m.num_letters() as u32 {
                let hits: Vec<u8> = es.iter().filter(|(lab, _)| label_holds(lab, l)).map(|&(_, d)| d).collect();
                prop_assert_eq!(hits, vec![m.step(s as u8, l)], "state {} letter {}\n{}", s, l, hoa);
            }
        }
    }
}
