//! Formula classification for `tamp ltl check`, decided on the automata (not syntactically).
//!
//! Definitions (Kupferman-Vardi; Bauer-Leucker-Schallhart for monitorability), with `L` the
//! set of infinite words satisfying the formula and the monitor's verdict after each prefix:
//!
//! * **safety**: every word outside `L` has a bad prefix (a prefix with verdict `reject`).
//!   Decided as: no word both keeps every prefix non-reject and satisfies `!phi`, i.e. the
//!   product of the monitor's non-reject part with the Büchi tableau of `!phi` is empty.
//! * **co-safety** (guarantee): every word in `L` has a good prefix (verdict `accept`);
//!   the product of the monitor's non-accept part with the tableau of `phi` is empty.
//! * **monitorable**: from every reachable monitor state some finite extension reaches a
//!   state whose verdict is `accept` or `reject` (no "ugly" prefix).

use std::collections::HashMap;

use super::compile::Budget;
use super::error::LtlError;
use super::monitor::{Monitor, Verdict};
use super::tableau::{StateId, Tableau, live_nodes};

/// What `tamp ltl check` reports.
#[derive(Clone, Debug)]
pub struct Analysis {
    pub monitor: Monitor,
    pub tableau_states: usize,
    pub safety: bool,
    pub cosafety: bool,
    pub monitorable: bool,
}

/// Compiles `src` and classifies it.
pub fn analyze(src: &str) -> Result<Analysis, LtlError> {
    let budget = Budget::default();
    let (monitor, c) = Monitor::compile_parts(src, &budget)?;
    let safety = !product_nonempty(&monitor, &c.tableau, c.neg_root, Verdict::Reject, &budget)?;
    let cosafety = !product_nonempty(&monitor, &c.tableau, c.pos_root, Verdict::Accept, &budget)?;
    let monitorable = monitorable(&monitor);
    Ok(Analysis {
        tableau_states: c.tableau.num_states(),
        monitor,
        safety,
        cosafety,
        monitorable,
    })
}

/// Is there an infinite word that never visits a monitor state with verdict `avoid` and is
/// accepted by the tableau from `root`?
fn product_nonempty(
    m: &Monitor,
    t: &Tableau,
    root: Option<StateId>,
    avoid: Verdict,
    budget: &Budget,
) -> Result<bool, LtlError> {
    let Some(root) = root.filter(|&r| t.is_live(r)) else {
        return Ok(false);
    };
    let start = m.initial();
    if m.verdict(start) == avoid {
        return Ok(false);
    }
    let mut ids: HashMap<(u8, StateId), u32> = HashMap::from([((start, root), 0)]);
    let mut nodes = vec![(start, root)];
    let mut succ: Vec<Vec<(u32, u128)>> = Vec::new();
    while succ.len() < nodes.len() {
        let (ms, ts) = nodes[succ.len()];
        let mut out = Vec::new();
        for l in 0..m.num_letters() as u32 {
            let m2 = m.step(ms, l);
            if m.verdict(m2) == avoid {
                continue;
            }
            for tr in t
                .transitions(ts)
                .iter()
                .filter(|tr| tr.enabled(l) && t.is_live(tr.to))
            {
                let key = (m2, tr.to);
                let id = *ids.entry(key).or_insert_with(|| {
                    nodes.push(key);
                    nodes.len() as u32 - 1
                });
                out.push((id, tr.postponed));
            }
        }
        succ.push(out);
        if nodes.len() > budget.dfa_cells {
            return Err(LtlError::Budget {
                what: "classification product states",
                limit: budget.dfa_cells,
            });
        }
    }
    Ok(live_nodes(&succ)[0])
}

/// Every state can reach a decided (accept or reject) state.
fn monitorable(m: &Monitor) -> bool {
    let n = m.num_states();
    let mut decided: Vec<bool> = (0..n).map(|s| m.verdict(s as u8) != Verdict::Undecided).collect();
    // Backward fixpoint; n <= 255 so the quadratic sweep is cheap.
    loop {
        let mut changed = false;
        for s in 0..n {
            if !decided[s] && (0..m.num_letters() as u32).any(|l| decided[m.step(s as u8, l) as usize]) {
                decided[s] = true;
                changed = true;
            }
        }
        if !changed {
            return decided.iter().all(|&d| d);
        }
    }
}
