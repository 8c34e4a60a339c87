//! HOA v1 export (<https://adl.github.io/hoaf/>) of a compiled monitor.
//!
//! The monitor is written as a deterministic, complete, state-based Büchi automaton with
//! explicit transition labels. Each state's name is its verdict (`"accept"`, `"reject"`,
//! `"undecided"`), repeated in the tool-specific header `tamp-verdicts:` (one name per state,
//! in state order; lower-case headers may be ignored by other tools). The acceptance set
//! `{0}` marks the accept-verdict states; since accept is absorbing, the Büchi language is
//! the set of words that have a good (informative) prefix.

use std::fmt::Write;

use super::monitor::{Monitor, Verdict};

pub fn to_hoa(m: &Monitor) -> String {
    let mut out = String::new();
    let k = m.propositions().len();
    let _ = writeln!(out, "HOA: v1");
    let _ = writeln!(out, "name: \"LTL3 monitor for {}\"", escape(m.source()));
    let _ = writeln!(out, "States: {}", m.num_states());
    let _ = writeln!(out, "Start: {}", m.initial());
    let _ = write!(out, "AP: {k}");
    for p in m.propositions() {
        let _ = write!(out, " \"{}\"", escape(p));
    }
    out.push('\n');
    let _ = writeln!(out, "acc-name: Buchi");
    let _ = writeln!(out, "Acceptance: 1 Inf(0)");
    let _ = writeln!(
        out,
        "properties: trans-labels explicit-labels state-acc deterministic complete"
    );
    let _ = write!(out, "tamp-verdicts:");
    for s in 0..m.num_states() {
        let _ = write!(out, " \"{}\"", m.verdict(s as u8));
    }
    out.push('\n');
    let _ = writeln!(out, "--BODY--");
    for s in 0..m.num_states() as u8 {
        let v = m.verdict(s);
        let acc = if v == Verdict::Accept { " {0}" } else { "" };
        let _ = writeln!(out, "State: {s} \"{v}\"{acc}");
        // Group the letters by successor, in order of first appearance.
        let mut groups: Vec<(u8, Vec<u32>)> = Vec::new();
        for l in 0..m.num_letters() as u32 {
            let t = m.step(s, l);
            match groups.iter_mut().find(|(d, _)| *d == t) {
                Some((_, ls)) => ls.push(l),
                None => groups.push((t, vec![l])),
            }
        }
        for (dest, ls) in groups {
            let _ = writeln!(out, "[{}] {dest}", label(&ls, k, m.num_letters()));
        }
    }
    let _ = writeln!(out, "--END--");
    out
}

/// A boolean label over AP indices for the letter set `ls`: `t`, or a disjunction of cubes
/// obtained by merging minterms that differ in one variable (a simple Quine-McCluskey pass
/// without the covering step; exact, not always minimal).
fn label(ls: &[u32], k: usize, letters: usize) -> String {
    if ls.len() == letters {
        return "t".into();
    }
    // A cube is (care mask, values).
    let full = (letters as u32).wrapping_sub(1);
    let mut cubes: Vec<(u32, u32)> = ls.iter().map(|&l| (full, l)).collect();
    loop {
        let mut merged: Vec<(u32, u32)> = Vec::new();
        let mut used = vec![false; cubes.len()];
        for i in 0..cubes.len() {
            for j in i + 1..cubes.len() {
                let (ci, vi) = cubes[i];
                let (cj, vj) = cubes[j];
                let diff = vi ^ vj;
                if ci == cj && diff.count_ones() == 1 && diff & ci != 0 {
                    let c = (ci & !diff, vi & !diff);
                    if !merged.contains(&c) {
                        merged.push(c);
                    }
                    used[i] = true;
                    used[j] = true;
                }
            }
        }
        if merged.is_empty() {
            break;
        }
        for (i, c) in cubes.iter().enumerate() {
            if !used[i] && !merged.contains(c) {
                merged.push(*c);
            }
        }
        cubes = merged;
    }
    cubes
        .iter()
        .map(|&(care, val)| {
            let lits: Vec<String> = (0..k)
                .filter(|&i| care & (1 << i) != 0)
                .map(|i| {
                    if val & (1 << i) != 0 {
                        format!("{i}")
                    } else {
                        format!("!{i}")
                    }
                })
                .collect();
            if lits.is_empty() {
                "t".to_string()
            } else {
                lits.join("&")
            }
        })
        .collect::<Vec<_>>()
        .join(" | ")
}

/// HOA string body: backslash and quote escaped, line breaks and tabs as spaces (a formula
/// may span lines).
fn escape(s: &str) -> String {
    s.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace(['\n', '\r', '\t'], " ")
}
