//! `tamp ltl ...`: verdicts over a trace file, HOA export, formula checks.
//!
//! Propositions here are free names (not bound to the world's predicates). Bad formulas and
//! bad trace files are [`BadInput`] (exit code 2).

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use tamp_engine::ltl::{Monitor, analyze};

use crate::cli::BadInput;

#[derive(Args, Debug)]
pub struct LtlArgs {
    #[command(subcommand)]
    which: Which,
}

#[derive(Subcommand, Debug)]
enum Which {
    /// Print the LTL3 verdict (accept, reject, undecided) after each prefix 1..n of a trace.
    ///
    /// The trace file has one step per line: the comma-separated propositions true at that
    /// step (an empty line: none). Propositions the formula does not mention are ignored.
    Verdicts {
        #[command(flatten)]
        formula: FormulaArg,
        /// Trace file, one step per line.
        #[arg(long)]
        trace: PathBuf,
    },
    /// Print the compiled monitor in HOA v1 (state names and `tamp-verdicts:` give verdicts).
    Hoa {
        #[command(flatten)]
        formula: FormulaArg,
    },
    /// Print propositions, automaton size and the safety / co-safety / monitorable classes.
    ///
    /// safety: every violating word has a prefix whose verdict is reject. co-safety: every
    /// satisfying word has a prefix whose verdict is accept. monitorable: from every
    /// reachable monitor state some finite extension reaches accept or reject. All three are
    /// decided exactly on the automata (monitor x Büchi tableau emptiness, reachability).
    Check {
        #[command(flatten)]
        formula: FormulaArg,
    },
}

/// The formula: on the command line, or in a file (one formula; `#` comment lines ignored).
#[derive(Args, Debug)]
#[group(required = true, multiple = false)]
struct FormulaArg {
    /// Formula in Spot syntax, e.g. `G (a -> F b)`.
    #[arg(long)]
    formula: Option<String>,
    /// A file holding the formula (lines joined; lines starting with `#` are comments).
    #[arg(long, value_name = "FILE")]
    formula_file: Option<PathBuf>,
}

impl FormulaArg {
    fn text(&self) -> anyhow::Result<String> {
        match (&self.formula, &self.formula_file) {
            (Some(f), _) => Ok(f.clone()),
            (None, Some(p)) => {
                let text = std::fs::read_to_string(p)
                    .map_err(|e| BadInput(format!("--formula-file {}: {e}", p.display())))?;
                let f: Vec<&str> = text
                    .lines()
                    .map(str::trim)
                    .filter(|l| !l.is_empty() && !l.starts_with('#'))
                    .collect();
                if f.is_empty() {
                    return Err(BadInput(format!("--formula-file {}: no formula in it", p.display())).into());
                }
                Ok(f.join(" "))
            }
            (None, None) => Err(BadInput("give --formula or --formula-file".into()).into()),
        }
    }
}

pub fn run(args: LtlArgs) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    let text = match args.which {
        Which::Verdicts { formula, trace } => verdicts(&formula.text()?, &trace)?,
        Which::Hoa { formula } => compile(&formula.text()?)?.to_hoa(),
        Which::Check { formula } => check(&formula.text()?)?,
    };
    out.write_all(text.as_bytes()).context("writing to stdout")?;
    Ok(())
}

fn compile(formula: &str) -> anyhow::Result<Monitor> {
    Monitor::compile(formula).map_err(|e| BadInput(format!("formula `{formula}`: {e}")).into())
}

fn verdicts(formula: &str, trace: &Path) -> anyhow::Result<String> {
    let m = compile(formula)?;
    let bytes = std::fs::read(trace)
        .map_err(|e| BadInput(format!("cannot read trace file {}: {e}", trace.display())))?;
    let text = String::from_utf8(bytes)
        .map_err(|_| BadInput(format!("trace file {} is not UTF-8", trace.display())))?;
    let letters = parse_trace(&text, m.propositions())
        .map_err(|e| BadInput(format!("trace file {}: {e}", trace.display())))?;
    let mut out = String::new();
    for v in m.verdicts(letters) {
        out.push_str(v.as_str());
        out.push('\n');
    }
    Ok(out)
}

/// One letter per line (bit `i` = `props[i]`); names outside `props` are ignored.
fn parse_trace(text: &str, props: &[String]) -> Result<Vec<u32>, String> {
    text.lines()
        .enumerate()
        .map(|(i, line)| {
            let line = line.trim();
            if line.is_empty() {
                return Ok(0);
            }
            line.split(',').try_fold(0u32, |letter, name| {
                let name = name.trim();
                if !is_identifier(name) {
                    return Err(format!(
                        "line {}: `{name}` is not a proposition name ([a-z_][a-z0-9_]*, comma-separated)",
                        i + 1
                    ));
                }
                Ok(match props.iter().position(|p| p == name) {
                    Some(bit) => letter | 1 << bit,
                    None => letter,
                })
            })
        })
        .collect()
}

fn is_identifier(s: &str) -> bool {
    let mut cs = s.chars();
    cs.next().is_some_and(|c| c.is_ascii_lowercase() || c == '_')
        && cs.all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
}

fn check(formula: &str) -> anyhow::Result<String> {
    let a = analyze(formula).map_err(|e| BadInput(format!("formula `{formula}`: {e}")))?;
    let m = &a.monitor;
    let props = if m.propositions().is_empty() {
        "(none)".to_string()
    } else {
        m.propositions().join(", ")
    };
    Ok(format!(
        "formula: {}\npropositions: {props}\nstates: {}\ntableau_states: {}\ninitial_verdict: {}\n\
         safety: {}\nco-safety: {}\nmonitorable: {}\n",
        m.source(),
        m.num_states(),
        a.tableau_states,
        m.verdict(m.initial()),
        a.safety,
        a.cosafety,
        a.monitorable
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trace_lines_become_letters() {
        let props = vec!["a".to_string(), "b".to_string()];
        assert_eq!(parse_trace("a\n\nb, a\nzzz\n", &props), Ok(vec![1, 0, 3, 0]));
        assert!(parse_trace("a,\n", &props).is_err());
        assert!(parse_trace("a b\n", &props).unwrap_err().contains("line 1"));
        assert_eq!(parse_trace("", &props), Ok(vec![]));
        assert_eq!(parse_trace("a\r\nb\r\n", &props), Ok(vec![1, 2]));
    }
}
