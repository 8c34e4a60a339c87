//! `configs/pretrained/manifest.toml`: what `tamp train all --ship` writes, and the update
//! `tamp train high-level --ship` makes when one high level is retrained alone (its
//! `[[policy]]` entry replaced or added, with the commit and command that produced it).

use std::path::{Path, PathBuf};

use super::JobSummary;

/// Where `--ship` writes: the source tree's `configs/pretrained/` (not `$TAMP_PRETRAINED`).
pub fn ship_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/pretrained")
}

/// The manifest's opening comment.
pub const HEADER: &str = "# Shipped policies: produced by the command below; `tamp plan --low-level learned --prior learned`\n\
     # and evaluation load them from here. Success rates: held-out worlds (seed EVAL_SEED) of each\n\
     # policy's own generator; the high level: greedy over the options on full-task worlds, no search,\n\
     # with Uniform over the same options as its baseline. A [[policy]] with its own `commit` and\n\
     # `command` was retrained alone after the [run] (same config and seed scheme, so the [run]'s\n\
     # command reproduces it too).\n";

/// One `[[policy]]` entry (ends with a blank line).
pub fn policy_block(j: &JobSummary) -> String {
    let r = &j.rates;
    let mut m = format!(
        "[[policy]]\nname = {:?}\nfile = {:?}\nsteps = {}\nseed = {}\ntrain_seconds = {:.1}\neval_worlds = {}\n\
         success_pct = {:.1}\nviolation_pct = {:.1}\ncollision_pct = {:.1}\nother_pct = {:.1}\nmean_return = {:.1}\n",
        j.name,
        j.file,
        j.steps,
        j.seed,
        j.seconds,
        r.worlds,
        r.pct(r.success),
        r.pct(r.violation),
        r.pct(r.collision),
        r.pct(r.other),
        r.mean_return
    );
    if let Some(b) = &j.baseline {
        m.push_str(&format!(
            "uniform_success_pct = {:.1}\nuniform_mean_return = {:.1}\n",
            b.pct(b.success),
            b.mean_return
        ));
    }
    m.push('\n');
    m
}

/// The `[config]` table holding a training config's text.
pub fn config_block(config_text: &str) -> String {
    format!("[config]\ntext = '''\n{config_text}'''\n")
}

/// A manifest cut at its table headers: the preamble (comments and `[run]`), the
/// `[[policy]]` blocks, and the `[config]` table.
struct Parts<'a> {
    preamble: &'a str,
    policies: Vec<&'a str>,
    config: &'a str,
}

fn split(text: &str) -> anyhow::Result<Parts<'_>> {
    let bad = |what: &str| anyhow::anyhow!("manifest.toml: {what} (write it with `tamp train all --ship`)");
    let config_at = line_starting(text, "[config]", 0).ok_or_else(|| bad("no [config] table"))?;
    let first = line_starting(text, "[[policy]]", 0).unwrap_or(config_at);
    if first > config_at {
        return Err(bad("[[policy]] after [config]"));
    }
    let mut policies = Vec::new();
    let mut at = first;
    while at < config_at {
        let next = line_starting(text, "[[policy]]", at + 1).map_or(config_at, |n| n.min(config_at));
        policies.push(&text[at..next]);
        at = next;
    }
    Ok(Parts {
        preamble: &text[..first],
        policies,
        config: &text[config_at..],
    })
}

/// Byte offset of the first line at or after `from` that starts with `prefix`.
fn line_starting(text: &str, prefix: &str, from: usize) -> Option<usize> {
    let mut at = from;
    if at > 0 && text.as_bytes().get(at - 1) != Some(&b'\n') {
        at = at + text[at..].find('\n')? + 1;
    }
    while at < text.len() {
        if text[at..].starts_with(prefix) {
            return Some(at);
        }
        at += text[at..].find('\n')? + 1;
    }
    None
}

/// The `name` of a `[[policy]]` block.
fn block_name(block: &str) -> Option<&str> {
    block
        .lines()
        .find_map(|l| l.strip_prefix("name = "))
        .map(|v| v.trim().trim_matches('"'))
}

/// The manifest with `block`'s policy (by name) replaced, or added after the last high-level
/// entry (where `train all` writes the high levels) or else after the last entry; the
/// header comment refreshed and, given a config text, `[config]` replaced by it.
pub fn upsert_policy(text: &str, block: &str, config_text: Option<&str>) -> anyhow::Result<String> {
    let parts = split(text)?;
    let name = block_name(block).ok_or_else(|| anyhow::anyhow!("a [[policy]] block without a name"))?;
    let mut policies: Vec<&str> = parts.policies.clone();
    match policies.iter().position(|b| block_name(b) == Some(name)) {
        Some(i) => policies[i] = block,
        None => {
            let at = policies
                .iter()
                .rposition(|b| block_name(b).is_some_and(|n| n.starts_with("high_level")))
                .map_or(policies.len(), |i| i + 1);
            policies.insert(at, block);
        }
    }
    // The preamble: the current header comment, then everything from the first table on.
    let run = parts
        .preamble
        .find("\n[")
        .map(|i| &parts.preamble[i + 1..])
        .or_else(|| parts.preamble.starts_with('[').then_some(parts.preamble))
        .unwrap_or("");
    let mut out = String::from(HEADER);
    out.push_str(run);
    for b in policies {
        out.push_str(b);
    }
    match config_text {
        Some(t) => out.push_str(&config_block(t)),
        None => out.push_str(parts.config),
    }
    Ok(out)
}

/// Ships one job retrained alone: copies `out/<file>` to `dest` and upserts its entry (with
/// `commit` and `command`) into `dest/manifest.toml`, which must exist (`train all --ship`);
/// given a config text, the manifest's `[config]` becomes it.
pub fn ship_one(
    out: &Path,
    dest: &Path,
    job: &JobSummary,
    commit: &str,
    command: &str,
    config_text: Option<&str>,
) -> anyhow::Result<()> {
    let path = dest.join("manifest.toml");
    let text = std::fs::read_to_string(&path).map_err(|e| {
        anyhow::anyhow!(
            "{}: {e} (ship everything once with `tamp train all --ship`)",
            path.display()
        )
    })?;
    let mut block = policy_block(job);
    block.pop();
    block.push_str(&format!("commit = {commit:?}\ncommand = {command:?}\n\n"));
    let new = upsert_policy(&text, &block, config_text)?;
    let src = out.join(&job.file);
    std::fs::copy(&src, dest.join(&job.file)).map_err(|e| anyhow::anyhow!("{}: {e}", src.display()))?;
    std::fs::write(&path, new).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::Rates;

    fn job(name: &str, success: usize, baseline: bool) -> JobSummary {
        let r = Rates {
            worlds: 10,
            success,
            violation: 10 - success,
            collision: 0,
            other: 0,
            mean_return: 1.25,
            ..Rates::default()
        };
        JobSummary {
            name: name.into(),
            file: format!("{name}.safetensors"),
            steps: 100,
            seconds: 2.0,
            seed: 7,
            rates: r,
            baseline: baseline.then_some(r),
        }
    }

    fn manifest(jobs: &[JobSummary]) -> String {
        let mut m = String::from(HEADER);
        m.push_str("[run]\nseed = 1\nseconds = 3.0\n\n");
        for j in jobs {
            m.push_str(&policy_block(j));
        }
        m.push_str(&config_block("seed = 1\n"));
        m
    }

    #[test]
    fn upsert_replaces_a_policy_in_place_and_keeps_the_rest() {
        let old = manifest(&[
            job("default", 5, false),
            job("high_level", 5, true),
            job("e2e", 1, false),
        ]);
        let new = upsert_policy(&old, &policy_block(&job("high_level", 9, true)), None).unwrap();
        let want = manifest(&[
            job("default", 5, false),
            job("high_level", 9, true),
            job("e2e", 1, false),
        ]);
        assert_eq!(new, want);
        assert!(toml::from_str::<toml::Value>(&new).is_ok());
        // Replacing with the same entry is the identity.
        assert_eq!(
            upsert_policy(&new, &policy_block(&job("high_level", 9, true)), None).unwrap(),
            new
        );
    }

    #[test]
    fn upsert_adds_a_new_high_level_after_the_others_and_replaces_the_config() {
        let old = manifest(&[
            job("default", 5, false),
            job("high_level", 5, true),
            job("e2e", 1, false),
        ]);
        let new = upsert_policy(
            &old,
            &policy_block(&job("high_level_simple", 3, true)),
            Some("seed = 1\nhigh_level_sets = [\"learned\", \"simple\"]\n"),
        )
        .unwrap();
        let v: toml::Value = toml::from_str(&new).unwrap();
        let names: Vec<&str> = v["policy"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["name"].as_str().unwrap())
            .collect();
        assert_eq!(names, ["default", "high_level", "high_level_simple", "e2e"]);
        assert!(v["config"]["text"].as_str().unwrap().contains("simple"));
        assert_eq!(v["run"]["seconds"].as_float(), Some(3.0));
    }

    #[test]
    fn ship_one_copies_the_file_and_records_commit_and_command() {
        let root = std::env::temp_dir().join(format!("tamp-manifest-test-{}", std::process::id()));
        let (out, dest) = (root.join("out"), root.join("dest"));
        std::fs::create_dir_all(&out).unwrap();
        std::fs::create_dir_all(&dest).unwrap();
        let j = job("high_level_simple", 4, true);
        std::fs::write(out.join(&j.file), b"bits").unwrap();
        // No manifest yet: an error that says how to make one.
        let e = ship_one(&out, &dest, &j, "abc", "tamp train", None).unwrap_err();
        assert!(format!("{e:#}").contains("train all --ship"), "{e:#}");
        std::fs::write(
            dest.join("manifest.toml"),
            manifest(&[job("high_level", 5, true)]),
        )
        .unwrap();
        ship_one(&out, &dest, &j, "abc", "tamp train high-level", None).unwrap();
        assert_eq!(std::fs::read(dest.join(&j.file)).unwrap(), b"bits");
        let v: toml::Value =
            toml::from_str(&std::fs::read_to_string(dest.join("manifest.toml")).unwrap()).unwrap();
        let p = &v["policy"].as_array().unwrap()[1];
        assert_eq!(p["name"].as_str(), Some("high_level_simple"));
        assert_eq!(p["commit"].as_str(), Some("abc"));
        assert_eq!(p["command"].as_str(), Some("tamp train high-level"));
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn a_manifest_without_config_is_an_error() {
        assert!(upsert_policy("[run]\n", &policy_block(&job("x", 1, false)), None).is_err());
    }

    /// Every policy the shipped manifest lists is there, and each high level of the config it
    /// records has an entry with that config's steps and seed scheme. (Read line by line: the
    /// seeds are u64s beyond TOML's i64.)
    #[test]
    fn shipped_manifest_lists_the_shipped_files() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs/pretrained");
        let Ok(text) = std::fs::read_to_string(dir.join("manifest.toml")) else {
            return;
        };
        let parts = split(&text).unwrap();
        let field = |b: &str, k: &str| {
            b.lines()
                .find_map(|l| l.strip_prefix(k).and_then(|l| l.strip_prefix(" = ")))
                .map(|v| v.trim().trim_matches('"').to_string())
        };
        for b in &parts.policies {
            let file = field(b, "file").unwrap();
            assert!(dir.join(&file).is_file(), "{file} is listed but missing");
        }
        let config = parts
            .config
            .strip_prefix("[config]\ntext = '''\n")
            .and_then(|t| t.strip_suffix("'''\n"))
            .expect("[config] text");
        let tc = crate::train::TrainConfig::from_toml(config, "manifest [config]").unwrap();
        for set in &tc.high_level_sets {
            let stem = crate::train::high_level_stem(set);
            let b = parts
                .policies
                .iter()
                .find(|b| block_name(b) == Some(stem))
                .unwrap_or_else(|| panic!("no {stem} in the manifest"));
            assert_eq!(field(b, "steps"), Some(tc.high_level_dqn.total_steps.to_string()));
            assert_eq!(field(b, "seed"), Some(tc.job_seed(stem).to_string()));
        }
    }
}
