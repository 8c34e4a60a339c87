//! The monitor against an independent reference, on thousands of random formulas.
//!
//! The reference shares no code with the crate: its own formula type and generator, its own
//! printer (Spot syntax, fully parenthesised), and a direct evaluator of LTL on lasso words
//! `u v^omega` (fixpoints over the lasso's positions: `U`, `M` least, `R`, `W` greatest).
//!
//! Verdict reference after a prefix `p`: enumerate continuations `x y^omega` and evaluate
//! `p x y^omega`. A satisfying and a violating continuation found means `undecided`, proven
//! by witnesses. The monitor's `accept` (`reject`) claims are refuted by any violating
//! (satisfying) continuation: we try all with `|x| <= SX`, `1 <= |y| <= SY`, plus random
//! longer ones. When the monitor says `undecided` but the bounded search finds only one kind,
//! the search is deepened before the test fails, so the claim "decided" is only made by the
//! reference if no witness exists up to the deepest bound.
//!
//! Why the bounds suffice here: an ω-regular language accepted by a Büchi automaton with `n`
//! states that is non-empty contains a lasso with `|x| < n` and `|y| <= n` (a reachable
//! accepting cycle). For the residual languages of random formulas of depth <= 5, most of
//! the needed automata are tiny, and the test deepens to stems/loops of 4 (2 propositions)
//! whenever a witness is missing; any remaining gap would show up as a failure, never as a
//! silent pass (a wrong "decided" verdict from the monitor is refuted by a single witness).

use tamp_engine::ltl::{Monitor, Verdict};

/// A small deterministic generator (xorshift64*), so failures reproduce from the seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

#[derive(Clone, Debug)]
enum F {
    T,
    Ff,
    P(usize),
    Not(Box<F>),
    X(Box<F>),
    Ev(Box<F>),
    Al(Box<F>),
    Bin(&'static str, Box<F>, Box<F>),
}

const BINOPS: [&str; 9] = ["&", "|", "xor", "->", "<->", "U", "R", "W", "M"];
const NAMES: [&str; 3] = ["a", "b", "c"];

fn gen_formula(r: &mut Rng, depth: usize, props: usize) -> F {
    if depth == 0 || r.below(5) == 0 {
        return match r.below(12) {
            0 => F::T,
            1 => F::Ff,
            _ => F::P(r.below(props as u64) as usize),
        };
    }
    let sub = |r: &mut Rng| Box::new(gen_formula(r, depth - 1, props));
    match r.below(13) {
        0 => F::Not(sub(r)),
        1 => F::X(sub(r)),
        2 => F::Ev(sub(r)),
        3 => F::Al(sub(r)),
        k => {
            let op = BINOPS[(k as usize - 4) % BINOPS.len()];
            F::Bin(op, sub(r), sub(r))
        }
    }
}

fn print(f: &F) -> String {
    match f {
        F::T => "true".into(),
        F::Ff => "false".into(),
        F::P(i) => NAMES[*i].into(),
        F::Not(a) => format!("!({})", print(a)),
        F::X(a) => format!("X({})", print(a)),
        F::Ev(a) => format!("F({})", print(a)),
        F::Al(a) => format!("G({})", print(a)),
        F::Bin(op, a, b) => format!("({}) {op} ({})", print(a), print(b)),
    }
}

/// A lasso `stem loop^omega`; letters are bitmasks over `NAMES`.
struct Lasso<'a> {
    stem: &'a [u8],
    lp: &'a [u8],
}

impl Lasso<'_> {
    fn len(&self) -> usize {
        self.stem.len() + self.lp.len()
    }
    fn letter(&self, i: usize) -> u8 {
        if i < self.stem.len() {
            self.stem[i]
        } else {
            self.lp[i - self.stem.len()]
        }
    }
}

/// Truth of `f` at every position of the lasso, as a bitmask (bit i = position i).
fn eval(f: &F, w: &Lasso) -> u64 {
    let n = w.len();
    assert!(n <= 63);
    let full = (1u64 << n) - 1;
    // next(v): bit i = v at succ(i), succ(n-1) = stem length.
    let next = |v: u64| (v >> 1) | (((v >> w.stem.len()) & 1) << (n - 1));
    let lfp = |a: u64, b: u64, and_form: bool| {
        // U: r = b | (a & X r), least; M: r = b & (a | X r), least.
        let mut r = 0u64;
        loop {
            let x = next(r);
            let r2 = if and_form { b & (a | x) } else { b | (a & x) };
            if r2 == r {
                return r;
            }
            r = r2;
        }
    };
    let gfp = |a: u64, b: u64, and_form: bool| {
        // R: r = b & (a | X r), greatest; W: r = b | (a & X r), greatest.
        let mut r = full;
        loop {
            let x = next(r);
            let r2 = if and_form { b & (a | x) } else { b | (a & x) };
            if r2 == r {
                return r;
            }
            r = r2;
        }
    };
    match f {
        F::T => full,
        F::Ff => 0,
        F::P(p) => (0..n)
            .filter(|&i| w.letter(i) >> p & 1 == 1)
            .fold(0, |m, i| m | 1 << i),
        F::Not(a) => !eval(a, w) & full,
        F::X(a) => next(eval(a, w)),
        F::Ev(a) => lfp(full, eval(a, w), false),
        F::Al(a) => gfp(0, eval(a, w), true),
        F::Bin(op, a, b) => {
            let (x, y) = (eval(a, w), eval(b, w));
            match *op {
                "&" => x & y,
                "|" => x | y,
                "xor" => x ^ y,
                "->" => (!x | y) & full,
                "<->" => !(x ^ y) & full,
                "U" => lfp(x, y, false),
                "M" => lfp(x, y, true),
                "R" => gfp(x, y, true),
                "W" => gfp(x, y, false),
                _ => unreachable!(),
            }
        }
    }
}

fn holds(f: &F, stem: &[u8], lp: &[u8]) -> bool {
    eval(f, &Lasso { stem, lp }) & 1 == 1
}

/// All words over `letters` letters of length exactly `len`, appended to `prefix`.
fn for_each_word(letters: u8, len: usize, mut visit: impl FnMut(&[u8]) -> bool) -> bool {
    let mut w = vec![0u8; len];
    loop {
        if visit(&w) {
            return true;
        }
        let mut i = 0;
        loop {
            if i == len {
                return false;
            }
            w[i] += 1;
            if w[i] < letters {
                break;
            }
            w[i] = 0;
            i += 1;
        }
    }
}

/// Is there a continuation `x y^omega` (`|x| <= sx`, `1 <= |y| <= sy`) with
/// `holds(prefix x y^omega) == want`?
fn witness(f: &F, prefix: &[u8], letters: u8, sx: usize, sy: usize, want: bool) -> bool {
    let mut stem = prefix.to_vec();
    for lx in 0..=sx {
        let found = for_each_word(letters, lx, |x| {
            stem.truncate(prefix.len());
            stem.extend_from_slice(x);
            (1..=sy).any(|ly| for_each_word(letters, ly, |y| holds(f, &stem, y) == want))
        });
        if found {
            return true;
        }
    }
    false
}

/// Random continuations up to length 8+8, for refuting decided verdicts with long witnesses.
fn random_witness(f: &F, prefix: &[u8], letters: u8, r: &mut Rng, tries: usize, want: bool) -> bool {
    (0..tries).any(|_| {
        let mut stem = prefix.to_vec();
        stem.extend((0..r.below(9)).map(|_| r.below(letters as u64) as u8));
        let lp: Vec<u8> = (0..1 + r.below(8))
            .map(|_| r.below(letters as u64) as u8)
            .collect();
        holds(f, &stem, &lp) == want
    })
}

#[derive(Default, Debug)]
struct Tally {
    formulas: usize,
    accept: usize,
    reject: usize,
    undecided: usize,
    deepened: usize,
}

/// Checks the monitor's verdict after `prefix` against the reference; panics on mismatch.
#[allow(clippy::too_many_arguments)]
fn check_prefix(f: &F, src: &str, prefix: &[u8], got: Verdict, props: usize, r: &mut Rng, t: &mut Tally) {
    let letters = 1u8 << props;
    let (sx, sy, deep) = if props == 2 { (2, 3, 4) } else { (1, 2, 3) };
    let fail = |what: &str| {
        panic!(
            "{src}\nprefix {prefix:?} (bit i = {:?}[i]): monitor says {got}, {what}",
            NAMES
        )
    };
    match got {
        Verdict::Accept => {
            t.accept += 1;
            if witness(f, prefix, letters, sx, sy, false) || random_witness(f, prefix, letters, r, 200, false)
            {
                fail("but a violating continuation exists");
            }
        }
        Verdict::Reject => {
            t.reject += 1;
            if witness(f, prefix, letters, sx, sy, true) || random_witness(f, prefix, letters, r, 200, true) {
                fail("but a satisfying continuation exists");
            }
        }
        Verdict::Undecided => {
            t.undecided += 1;
            for want in [true, false] {
                let quick = witness(f, prefix, letters, sx, sy, want)
                    || random_witness(f, prefix, letters, r, 200, want);
                if !quick {
                    t.deepened += 1;
                    if !witness(f, prefix, letters, deep, deep, want) {
                        fail(&format!(
                            "but no continuation with holds = {want} up to stem/loop {deep}"
                        ));
                    }
                }
            }
        }
    }
}

fn run_random(seed: u64, count: usize, props: usize, max_depth: usize) -> Tally {
    let mut r = Rng(seed);
    let mut t = Tally::default();
    for _ in 0..count {
        let depth = 1 + r.below(max_depth as u64) as usize;
        let f = gen_formula(&mut r, depth, props);
        let src = print(&f);
        let m = Monitor::compile(&src).unwrap_or_else(|e| panic!("{src}: {e}"));
        // Map the reference's letter bits (NAMES index) to the monitor's.
        let to_monitor = |l: u8| {
            m.propositions()
                .iter()
                .enumerate()
                .filter(|(_, name)| {
                    NAMES
                        .iter()
                        .position(|n| n == name)
                        .is_some_and(|i| l >> i & 1 == 1)
                })
                .fold(0u32, |acc, (j, _)| acc | 1 << j)
        };
        let len = 1 + r.below(6) as usize;
        let trace: Vec<u8> = (0..len).map(|_| r.below(1 << props) as u8).collect();
        let mut s = m.initial();
        check_prefix(&f, &src, &[], m.verdict(s), props, &mut r, &mut t);
        for i in 0..len {
            s = m.step(s, to_monitor(trace[i]));
            check_prefix(&f, &src, &trace[..=i], m.verdict(s), props, &mut r, &mut t);
        }
        t.formulas += 1;
    }
    t
}

fn assert_meaningful(t: &Tally) {
    eprintln!("{t:?}");
    let checks = t.accept + t.reject + t.undecided;
    // Every verdict class must be exercised substantially, or the test proves little.
    assert!(
        t.accept * 20 > checks && t.reject * 20 > checks && t.undecided * 20 > checks,
        "{t:?}"
    );
}

#[test]
fn random_formulas_two_props_agree_with_reference() {
    assert_meaningful(&run_random(0x5eed_0001, 2500, 2, 5));
}

#[test]
fn random_formulas_three_props_agree_with_reference() {
    assert_meaningful(&run_random(0x5eed_0002, 1000, 3, 5));
}

#[test]
fn evaluator_sanity() {
    // The reference evaluator itself, on hand-checked lassos (a = bit 0, b = bit 1).
    let a = || Box::new(F::P(0));
    let b = || Box::new(F::P(1));
    assert!(holds(&F::Bin("U", a(), b()), &[1, 1], &[2]));
    assert!(!holds(&F::Bin("U", a(), b()), &[], &[1]));
    assert!(holds(&F::Bin("W", a(), b()), &[], &[1]));
    assert!(holds(&F::Al(Box::new(F::Ev(a()))), &[0, 0], &[0, 1]));
    assert!(!holds(&F::Ev(Box::new(F::Al(a()))), &[1], &[0, 1]));
    assert!(holds(&F::X(a()), &[0], &[1]));
    assert!(holds(&F::Bin("R", a(), b()), &[2, 3], &[0]));
    assert!(!holds(&F::Bin("M", a(), b()), &[], &[2]));
    assert!(holds(&F::Bin("M", a(), b()), &[2, 3], &[0]));
}

/// Spot's binding strength of a binary operator: (level, right-associative).
fn level(op: &str) -> (u8, bool) {
    match op {
        "->" | "<->" => (1, true),
        "|" => (2, false),
        "xor" => (3, false),
        "&" => (4, false),
        _ => (5, true),
    }
}

/// Prints with only the parentheses Spot's precedence table requires.
fn print_min(f: &F, min: u8) -> String {
    match f {
        F::Not(a) => format!("!{}", print_min(a, 6)),
        F::X(a) => format!("X {}", print_min(a, 6)),
        F::Ev(a) => format!("F {}", print_min(a, 6)),
        F::Al(a) => format!("G {}", print_min(a, 6)),
        F::Bin(op, a, b) => {
            let (lvl, right) = level(op);
            let (lmin, rmin) = if right { (lvl + 1, lvl) } else { (lvl, lvl + 1) };
            let s = format!("{} {op} {}", print_min(a, lmin), print_min(b, rmin));
            if lvl < min { format!("({s})") } else { s }
        }
        _ => print(f),
    }
}

/// The whole transition/verdict table, for comparing two monitors.
fn table(m: &Monitor) -> Vec<(Verdict, Vec<u8>)> {
    (0..m.num_states() as u8)
        .map(|s| {
            (
                m.verdict(s),
                (0..m.num_letters() as u32).map(|l| m.step(s, l)).collect(),
            )
        })
        .collect()
}

#[test]
fn precedence_printing_gives_the_same_monitor() {
    let mut r = Rng(0x5eed_0003);
    for _ in 0..1500 {
        let depth = 1 + r.below(5) as usize;
        let f = gen_formula(&mut r, depth, 3);
        let (full, min) = (print(&f), print_min(&f, 0));
        let a = Monitor::compile(&full).unwrap_or_else(|e| panic!("{full}: {e}"));
        let b = Monitor::compile(&min).unwrap_or_else(|e| panic!("{min}: {e}"));
        assert_eq!(a.propositions(), b.propositions(), "{full} vs {min}");
        assert_eq!(table(&a), table(&b), "{full}\n   vs {min}");
    }
}
