//! A search tree as plain data: for recordings (`record::TreeRecord`), DOT and JSON files.

use std::fmt::Write as _;

use tamp_engine::{Reason, WorldSnapshot};

use super::tree::{NONE, Tree};
use crate::options::OptionSet;
use crate::record::{TreeNode, TreeRecord};

/// The tree as a `TreeRecord`; `chosen_path` is the most-visited path (root first).
pub fn tree_record(tree: &Tree<WorldSnapshot>, options: &OptionSet) -> TreeRecord {
    let nodes = (0..tree.len())
        .map(|n| TreeNode {
            parent: (tree.parent[n] != NONE).then_some(tree.parent[n] as usize),
            option: if n == 0 {
                "root".into()
            } else {
                options.options[tree.option[n] as usize].name().into()
            },
            visits: tree.visits[n],
            value: tree.q(n as u32) as f32,
            terminal: (tree.terminal[n] != 0).then(|| Reason::from_u8(tree.terminal[n]).name().to_string()),
        })
        .collect();
    let chosen_path = std::iter::once(0)
        .chain(tree.best_path().into_iter().map(|n| n as usize))
        .collect();
    TreeRecord { nodes, chosen_path }
}

/// Graphviz DOT: nodes labelled by option letter, visits and value; terminal leaves coloured
/// green (goal) or red (failure); the chosen path in bold.
pub fn to_dot(record: &TreeRecord, options: &OptionSet) -> String {
    let letter = |name: &str| {
        options
            .options
            .iter()
            .find(|o| o.name() == name)
            .map(|o| o.letter())
            .unwrap_or('*')
    };
    let mut s = String::from("digraph search {\n  node [shape=circle, fontname=\"Helvetica\"];\n");
    for (i, n) in record.nodes.iter().enumerate() {
        let colour = match n.terminal.as_deref() {
            Some("goal") => "palegreen",
            Some(_) => "lightcoral",
            None => "white",
        };
        let bold = if record.chosen_path.contains(&i) {
            ", penwidth=3"
        } else {
            ""
        };
        let _ = writeln!(
            s,
            "  n{i} [label=\"{}\\n{} / {:.0}\", style=filled, fillcolor={colour}{bold}];",
            if i == 0 { 'S' } else { letter(&n.option) },
            n.visits,
            n.value
        );
        if let Some(p) = n.parent {
            let _ = writeln!(s, "  n{p} -> n{i};");
        }
    }
    s.push_str("}\n");
    s
}
