//! Hand-checked monitor verdicts: the paper's three formulas, the exactness examples of
//! issue 3, and binding to the world's predicate bits.

use tamp_engine::ltl::{BoundMonitor, LtlError, Monitor, Verdict, analyze};
use tamp_engine::predicates::Predicate;

use Verdict::{Accept as A, Reject as R, Undecided as U};

/// Verdicts after each prefix of `trace`, whose steps list the true propositions.
fn run(formula: &str, trace: &[&[&str]]) -> Vec<Verdict> {
    let m = Monitor::compile(formula).unwrap_or_else(|e| panic!("{formula}: {e}"));
    let letters = trace.iter().map(|step| {
        step.iter()
            .map(|p| {
                let i = m
                    .propositions()
                    .iter()
                    .position(|q| q == p)
                    .expect("proposition in formula");
                1u32 << i
            })
            .fold(0, |a, b| a | b)
    });
    m.verdicts(letters.collect::<Vec<_>>()).collect()
}

const STOP: &str = "G (in_stop_region -> (in_stop_region U has_stopped_in_stop_region))";
const INTERSECTION: &str =
    "G ((in_intersection -> intersection_is_clear) & (!in_intersection U higher_priority))";
const WAIT: &str = "G (has_stopped_in_stop_region -> (in_stop_region | in_intersection))";

#[test]
fn exactness_examples() {
    // Unsatisfiable: rejected from the start (and so after the first step).
    assert_eq!(run("G F a & G !a", &[&[], &["a"]]), [R, R]);
    assert_eq!(
        Monitor::compile("G F a & G !a")
            .map(|m| m.verdict(m.initial()))
            .ok(),
        Some(R)
    );
    // Valid: accepted.
    assert_eq!(run("G F a | F G !a", &[&["a"], &[]]), [A, A]);
    // Never decided.
    assert_eq!(
        run("G (a -> F b)", &[&["a"], &["b"], &[], &["a", "b"], &["a"]]),
        [U, U, U, U, U]
    );
    let m = Monitor::compile("G (a -> F b)").expect("compiles");
    assert_eq!(m.num_states(), 1, "G (a -> F b) is one undecided state");
}

#[test]
fn simple_operators() {
    assert_eq!(run("a U b", &[&["a"], &["a"], &["b"], &[]]), [U, U, A, A]);
    assert_eq!(run("a U b", &[&["a"], &[], &["b"]]), [U, R, R]);
    assert_eq!(run("X a", &[&[], &["a"]]), [U, A]);
    assert_eq!(run("X X !a", &[&[], &[], &["a"]]), [U, U, R]);
    assert_eq!(run("a W b", &[&["a"], &["a"], &[]]), [U, U, R]);
    assert_eq!(run("a R b", &[&["b"], &["a", "b"], &[]]), [U, A, A]);
    assert_eq!(run("a M b", &[&["b"], &["b"], &["a"]]), [U, U, R]);
    assert_eq!(run("true", &[&[]]), [A]);
    assert_eq!(run("false", &[&[]]), [R]);
    assert_eq!(run("F G a", &[&["a"], &[]]), [U, U]);
    assert_eq!(run("(a xor b) <-> X c", &[&["a"], &["c"]]), [U, A]);
    assert_eq!(run("(a xor b) <-> X c", &[&["a", "b"], &["c"]]), [U, R]);
}

#[test]
fn paper_stop_rule() {
    // Enter the stop region, stay until stopped, then leave: never violated (G: never accepted).
    let s = "in_stop_region";
    let h = "has_stopped_in_stop_region";
    assert_eq!(run(STOP, &[&[], &[s], &[s], &[s, h], &[h], &[h]]), [U; 6]);
    // Leaving the stop region before having stopped: violation at that step.
    assert_eq!(run(STOP, &[&[], &[s], &[s], &[]]), [U, U, U, R]);
    // Once rejected, rejected forever.
    assert_eq!(run(STOP, &[&[s], &[], &[s, h]]), [U, R, R]);
    // Stopped on the first tick in the region: fine.
    assert_eq!(run(STOP, &[&[s, h], &[h]]), [U, U]);
}

#[test]
fn paper_intersection_rule() {
    let i = "in_intersection";
    let c = "intersection_is_clear";
    let p = "higher_priority";
    // Wait outside until priority, then cross while clear.
    // higher_priority must hold throughout the crossing (it stays true until the car leaves).
    assert_eq!(
        run(INTERSECTION, &[&[], &[], &[p], &[i, c, p], &[i, c, p], &[]]),
        [U; 6]
    );
    assert_eq!(run(INTERSECTION, &[&[p], &[i, c, p], &[i, c]]), [U, U, R]);
    // Entering before having priority: rejected.
    assert_eq!(run(INTERSECTION, &[&[], &[i, c]]), [U, R]);
    // Entering while not clear (with priority): rejected.
    assert_eq!(run(INTERSECTION, &[&[p], &[i, p]]), [U, R]);
    // Priority and entering on the same tick satisfies the until's right side.
    assert_eq!(run(INTERSECTION, &[&[i, c, p]]), [U]);
}

#[test]
fn paper_wait_rule() {
    let h = "has_stopped_in_stop_region";
    let s = "in_stop_region";
    let i = "in_intersection";
    assert_eq!(run(WAIT, &[&[], &[s], &[s, h], &[i, h], &[i, h]]), [U; 5]);
    assert_eq!(run(WAIT, &[&[s, h], &[h]]), [U, R]);
}

#[test]
fn paper_formulas_classification() {
    // The two global rules contain an until whose right side may be postponed forever
    // (`in_stop_region` held forever without stopping), so they are not safety properties,
    // but every prefix can still be extended to a violation: monitorable.
    for f in [STOP, INTERSECTION] {
        let a = analyze(f).expect("compiles");
        assert!(!a.safety && !a.cosafety && a.monitorable, "{f}: {a:?}");
    }
    let a = analyze(WAIT).expect("compiles");
    assert!(a.safety && !a.cosafety && a.monitorable);
    let a = analyze("G (a -> F b)").expect("compiles");
    assert!(!a.safety && !a.cosafety && !a.monitorable);
    let a = analyze("F a").expect("compiles");
    assert!(!a.safety && a.cosafety && a.monitorable);
    // Safety, but not syntactically: G a | G b is safety; F G a is neither.
    assert!(analyze("G a | G b").expect("compiles").safety);
    let fg = analyze("F G a").expect("compiles");
    assert!(!fg.safety && !fg.cosafety && !fg.monitorable);
    // Monitorable but neither: (a U b) | G F c ... accept after b, never rejected.
    let m = analyze("a U b | G F c").expect("compiles");
    assert!(!m.safety && !m.cosafety && !m.monitorable);
    let m = analyze("(F a) & G F b").expect("compiles");
    assert!(!m.safety && !m.cosafety && !m.monitorable);
    let m = analyze("G b & F G F a").expect("compiles");
    assert!(m.monitorable && !m.safety && !m.cosafety);
}

#[test]
fn bound_monitor_uses_predicate_bits() {
    let m = Monitor::compile(STOP).expect("compiles");
    let b = BoundMonitor::bind(&m).expect("binds");
    let s = Predicate::InStopRegion.bit();
    let h = Predicate::HasStoppedInStopRegion.bit();
    // Unrelated bits (on route, over speed limit) must not matter.
    let noise = Predicate::OnRoute.bit() | Predicate::OverSpeedLimit.bit();
    let mut st = b.initial();
    for mask in [noise, s | noise, s] {
        st = b.step_mask(st, mask);
        assert_eq!(b.verdict(st), U);
        assert!(!b.is_reject(st));
    }
    st = b.step_mask(st, noise);
    assert!(b.is_reject(st));
    assert_eq!(b.verdict(st), R);
    // Stopping first keeps it alive.
    let mut st = b.initial();
    for mask in [s, s | h, h] {
        st = b.step_mask(st, mask);
    }
    assert_eq!(b.verdict(st), U);
    assert_eq!(b.source(), STOP);

    // step_batch agrees with step_mask on every world.
    let masks: Vec<u32> = (0..64u32).map(|i| i.wrapping_mul(2654435761u32) >> 5).collect();
    let mut states = vec![b.initial(); masks.len()];
    b.step_batch(&mut states, &masks);
    b.step_batch(&mut states, &masks);
    for (i, &mask) in masks.iter().enumerate() {
        assert_eq!(states[i], b.step_mask(b.step_mask(b.initial(), mask), mask));
    }
}

#[test]
fn unknown_proposition_is_named() {
    let m = Monitor::compile("G (in_stop_region -> no_such_thing)").expect("compiles");
    match BoundMonitor::bind(&m) {
        Err(e @ LtlError::UnknownProposition { .. }) => {
            assert!(e.to_string().contains("no_such_thing"))
        }
        other => panic!("expected UnknownProposition, got {other:?}"),
    }
}

#[test]
fn large_formulas_fail_cleanly_or_compile() {
    // Depth-6 nesting over 4 propositions: either a monitor or a budget error, fast.
    let f = "G ((a U (b R X c)) <-> (F (d W a) xor X (G c M (b U d))))";
    let t = std::time::Instant::now();
    match Monitor::compile(f) {
        Ok(m) => assert!(m.num_states() >= 1),
        Err(e) => assert!(
            matches!(e, LtlError::Budget { .. } | LtlError::TooManyStates { .. }),
            "{e}"
        ),
    }
    assert!(t.elapsed().as_secs() < 10);
    let many = (0..13).map(|i| format!("p{i}")).collect::<Vec<_>>().join(" & ");
    assert!(matches!(
        Monitor::compile(&many),
        Err(LtlError::TooManyPropositions { .. })
    ));
}

#[test]
fn paper_formulas_compile_fast_and_small() {
    for f in [STOP, INTERSECTION, WAIT] {
        let t = std::time::Instant::now();
        let m = Monitor::compile(f).expect("compiles");
        let dt = t.elapsed();
        assert!(m.num_states() <= 3, "{f}: {} states", m.num_states());
        // Generous for debug builds and a loaded machine; release takes microseconds.
        assert!(dt.as_millis() < 50, "{f}: {dt:?}");
    }
}
