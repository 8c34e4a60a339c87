//! Compiler fuzzing on short inputs: parse, compile (under a reduced budget) and
//! check the LTL3 invariants: verdicts are absorbing, HOA renders.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tamp_engine::ltl::{Budget, Monitor, Verdict};

fuzz_target!(|data: &[u8]| {
    if data.len() > 48 {
        return;
    }
    let Ok(src) = std::str::from_utf8(data) else {
        return;
    };
    // A tenth of the default budget: under ASAN a full-budget failure takes ~30 s, which
    // libFuzzer would report as a timeout although compilation ends with a Budget error.
    let budget = Budget {
        tableau_states: 2_000,
        branches_per_state: 5_000,
        dfa_cells: 1 << 16,
        max_props: 8,
        subset_work: 5_000_000,
        expansion_work: 100_000,
    };
    let Ok(m) = Monitor::compile_with(src, &budget) else {
        return;
    };
    for s in 0..m.num_states() as u8 {
        let v = m.verdict(s);
        for l in 0..m.num_letters() as u32 {
            let next = m.verdict(m.step(s, l));
            assert!(
                v == Verdict::Undecided || next == v,
                "{src}: verdict {v} left on letter {l}"
            );
        }
    }
    let _ = m.to_hoa();
});
