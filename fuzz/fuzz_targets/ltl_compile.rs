//! Compiler fuzzing on short inputs: parse, compile (bounded by the default budget) and
//! check the LTL3 invariants: verdicts are absorbing, HOA renders.
#![no_main]

use libfuzzer_sys::fuzz_target;
use tamp_engine::ltl::{Monitor, Verdict};

fuzz_target!(|data: &[u8]| {
    if data.len() > 48 {
        return;
    }
    let Ok(src) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(m) = Monitor::compile(src) else { return };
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
