//! LTL3 monitor construction: subset construction over the live tableau states of `phi` and
//! of `!phi` in product, verdict labelling, Moore minimisation.
//!
//! After a prefix `u`, let `P(u)` (resp. `N(u)`) be the live tableau states of `phi` (resp.
//! `!phi`) reachable by reading `u`. Some continuation of `u` satisfies `phi` iff `P(u)` is
//! non-empty, and some continuation violates it iff `N(u)` is non-empty. Hence the verdict
//! is `Reject` iff `P(u) = {}`, `Accept` iff `N(u) = {}`, `Undecided` otherwise. Both
//! verdicts are absorbing, so all reject (resp. accept) product states are collapsed into one
//! sink before minimisation.

use std::collections::{HashMap, VecDeque};

use super::ast::Formula;
use super::error::LtlError;
use super::monitor::Verdict;
use super::nnf::Arena;
use super::tableau::{StateId, Tableau};

/// Size limits that turn a blow-up into an [`LtlError::Budget`] instead of a hang.
#[derive(Clone, Debug)]
pub struct Budget {
    /// Tableau states for `phi` and `!phi` together.
    pub tableau_states: usize,
    /// Expansion branches when expanding one tableau state.
    pub branches_per_state: usize,
    /// Product (pre-minimisation) states times letters; eight times this bounds tableau
    /// states times letters (the per-letter successor cache).
    pub dfa_cells: usize,
    /// Propositions (a letter is a `u32`, tables have `2^props` columns).
    pub max_props: usize,
    /// Tableau-state visits during the subset construction.
    pub subset_work: usize,
    /// Expansion branches over all tableau states together.
    pub expansion_work: usize,
}

impl Default for Budget {
    fn default() -> Self {
        Budget {
            tableau_states: 10_000,
            branches_per_state: 20_000,
            dfa_cells: 1 << 19,
            max_props: 12,
            subset_work: 50_000_000,
            expansion_work: 4_000_000,
        }
    }
}

/// The tableau of `phi` and `!phi` with their initial states (`None`: the side is `false`).
pub struct Construction {
    pub tableau: Tableau,
    pub pos_root: Option<StateId>,
    pub neg_root: Option<StateId>,
}

/// A complete deterministic Moore machine over letters `0..letters`.
/// `table[s * letters + l]` is the successor of state `s` on letter `l`; state 0 is initial.
#[derive(Clone, Debug)]
pub struct Dfa {
    pub letters: usize,
    pub table: Vec<u32>,
    pub verdicts: Vec<Verdict>,
}

impl Dfa {
    pub fn num_states(&self) -> usize {
        self.verdicts.len()
    }

    pub fn step(&self, s: u32, l: usize) -> u32 {
        self.table[s as usize * self.letters + l]
    }
}

/// Builds and explores the tableau of `phi` and `!phi`.
pub fn construct(f: &Formula, props: &[String], budget: &Budget) -> Result<Construction, LtlError> {
    if props.len() > budget.max_props {
        return Err(LtlError::TooManyPropositions {
            found: props.len(),
            max: budget.max_props,
        });
    }
    let mut arena = Arena::default();
    let pos = arena.lower(f, false, props);
    let neg = arena.lower(f, true, props);
    let mut tableau = Tableau::new(arena);
    let pos_root = tableau.root(pos);
    let neg_root = tableau.root(neg);
    tableau.explore(budget)?;
    Ok(Construction {
        tableau,
        pos_root,
        neg_root,
    })
}

/// Subset-times-subset construction, then minimisation. `letters = 2^props`.
pub fn determinise(c: &Construction, letters: usize, budget: &Budget) -> Result<Dfa, LtlError> {
    type Key = (Vec<StateId>, Vec<StateId>);
    const SINK: StateId = StateId::MAX;
    let t = &c.tableau;
    // Reject sink: no live state for phi; accept sink: none for !phi.
    let canon = |p: Vec<StateId>, n: Vec<StateId>| -> Key {
        if p.is_empty() {
            (Vec::new(), vec![SINK])
        } else if n.is_empty() {
            (vec![SINK], Vec::new())
        } else {
            (p, n)
        }
    };
    let live_root = |r: Option<StateId>| r.filter(|&s| t.is_live(s)).into_iter().collect::<Vec<_>>();
    // Live successors of every tableau state on every letter, computed once.
    let cells = t.num_states().saturating_mul(letters);
    if cells > budget.dfa_cells.saturating_mul(8) {
        return Err(LtlError::Budget {
            what: "tableau states x letters",
            limit: budget.dfa_cells * 8,
        });
    }
    let step: Vec<Vec<StateId>> = (0..t.num_states() as StateId)
        .flat_map(|s| {
            (0..letters as u32).map(move |l| {
                let mut out: Vec<StateId> = t
                    .transitions(s)
                    .iter()
                    .filter(|tr| tr.enabled(l) && t.is_live(tr.to))
                    .map(|tr| tr.to)
                    .collect();
                out.sort_unstable();
                out.dedup();
                out
            })
        })
        .collect();
    let mut work = 0usize;
    let mut successors = |set: &[StateId], letter: u32| -> Result<Vec<StateId>, LtlError> {
        if set == [SINK] {
            return Ok(vec![SINK]);
        }
        let mut out: Vec<StateId> = Vec::new();
        for &s in set {
            out.extend_from_slice(&step[s as usize * letters + letter as usize]);
        }
        work += out.len();
        if work > budget.subset_work {
            return Err(LtlError::Budget {
                what: "subset construction work",
                limit: budget.subset_work,
            });
        }
        out.sort_unstable();
        out.dedup();
        Ok(out)
    };
    let verdict_of = |k: &Key| {
        if k.0.is_empty() {
            Verdict::Reject
        } else if k.1.is_empty() {
            Verdict::Accept
        } else {
            Verdict::Undecided
        }
    };

    let start = canon(live_root(c.pos_root), live_root(c.neg_root));
    let mut ids: HashMap<Key, u32> = HashMap::new();
    let mut keys: Vec<Key> = Vec::new();
    let mut queue = VecDeque::new();
    ids.insert(start.clone(), 0);
    keys.push(start);
    queue.push_back(0u32);
    let mut table: Vec<u32> = Vec::new();
    while let Some(s) = queue.pop_front() {
        // BFS order: state s's row is appended exactly when s is dequeued.
        debug_assert_eq!(table.len(), s as usize * letters);
        let (p, n) = keys[s as usize].clone();
        for l in 0..letters as u32 {
            let key = canon(successors(&p, l)?, successors(&n, l)?);
            let id = match ids.get(&key) {
                Some(&id) => id,
                None => {
                    let id = keys.len() as u32;
                    if (keys.len() + 1) * letters > budget.dfa_cells {
                        return Err(LtlError::Budget {
                            what: "deterministic states x letters",
                            limit: budget.dfa_cells,
                        });
                    }
                    ids.insert(key.clone(), id);
                    keys.push(key);
                    queue.push_back(id);
                    id
                }
            };
            table.push(id);
        }
    }
    let verdicts = keys.iter().map(verdict_of).collect();
    Ok(minimise(&Dfa {
        letters,
        table,
        verdicts,
    }))
}

/// Moore partition refinement (initial partition by verdict), then BFS renumbering from the
/// initial state so equal languages give identical tables.
pub fn minimise(d: &Dfa) -> Dfa {
    let n = d.num_states();
    let mut class: Vec<u32> = d.verdicts.iter().map(|v| *v as u32).collect();
    let mut num_classes = count_distinct(&class);
    loop {
        let mut sig_ids: HashMap<Vec<u32>, u32> = HashMap::new();
        let mut next = vec![0u32; n];
        for s in 0..n {
            let mut sig = Vec::with_capacity(d.letters + 1);
            sig.push(class[s]);
            sig.extend((0..d.letters).map(|l| class[d.step(s as u32, l) as usize]));
            let k = sig_ids.len() as u32;
            next[s] = *sig_ids.entry(sig).or_insert(k);
        }
        let m = sig_ids.len();
        class = next;
        if m == num_classes {
            break;
        }
        num_classes = m;
    }
    // Renumber classes in BFS order from the initial state's class.
    let mut order = vec![u32::MAX; num_classes];
    let mut reps: Vec<u32> = Vec::new();
    let mut queue = VecDeque::from([0u32]);
    order[class[0] as usize] = 0;
    reps.push(0);
    while let Some(s) = queue.pop_front() {
        for l in 0..d.letters {
            let t = d.step(s, l);
            let c = class[t as usize] as usize;
            if order[c] == u32::MAX {
                order[c] = reps.len() as u32;
                reps.push(t);
                queue.push_back(t);
            }
        }
    }
    let mut table = Vec::with_capacity(reps.len() * d.letters);
    for &r in &reps {
        table.extend((0..d.letters).map(|l| order[class[d.step(r, l) as usize] as usize]));
    }
    let verdicts = reps.iter().map(|&r| d.verdicts[r as usize]).collect();
    Dfa {
        letters: d.letters,
        table,
        verdicts,
    }
}

fn count_distinct(v: &[u32]) -> usize {
    let mut s = v.to_vec();
    s.sort_unstable();
    s.dedup();
    s.len()
}
