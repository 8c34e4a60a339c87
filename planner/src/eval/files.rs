//! The evaluation's files: the output directory's checks, writing `worlds.json`,
//! `table1.md`, `table1.csv` and `timing.json` (or a shard's), the policies' fingerprint, and
//! merging shards back into one run.

use super::*;

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

fn json<T: Serialize>(v: &T) -> anyhow::Result<String> {
    let mut s = serde_json::to_string_pretty(v)?;
    s.push('\n');
    Ok(s)
}

/// Writes the run's files to `out`: for a shard `shard-I-of-N.json` (+ `.timing.json`);
/// otherwise `worlds.json`, `table1.md`, `table1.csv`, `timing.json`. Returns the console table.
/// The files a run writes into its output directory (a shard's, or the whole table's).
pub fn output_files(shard: Option<Shard>) -> Vec<String> {
    match shard {
        Some(s) => vec![
            format!("shard-{}-of-{}.json", s.index, s.count),
            format!("shard-{}-of-{}.timing.json", s.index, s.count),
        ],
        None => ["worlds.json", "table1.md", "table1.csv", "timing.json"]
            .map(String::from)
            .to_vec(),
    }
}

/// Makes `out` ready before any work: creates it, and refuses (bad input) where an earlier
/// run's files would be replaced, unless `force`.
pub fn prepare_out(out: &Path, shard: Option<Shard>, force: bool) -> Result<(), BadInput> {
    std::fs::create_dir_all(out).map_err(|e| BadInput(format!("--out {}: {e}", out.display())))?;
    if !force && let Some(f) = output_files(shard).into_iter().find(|f| out.join(f).exists()) {
        return Err(BadInput(format!(
            "--out {}: {f} is there already (an earlier run's results); pass --force to replace them, or choose another --out",
            out.display()
        )));
    }
    Ok(())
}

pub fn write_outputs(
    config: &EvalConfig,
    run: &RunFile,
    timing: &Timing,
    out: &Path,
) -> anyhow::Result<String> {
    std::fs::create_dir_all(out).map_err(|e| anyhow::anyhow!("{}: {e}", out.display()))?;
    let rows = table(config, run);
    let banner = if run.header.partial {
        format!(
            "PARTIAL: the run was stopped after {} world episodes; each row's n counts the worlds it finished.\n\n",
            run.outcomes.len()
        )
    } else {
        String::new()
    };
    if let Some(s) = run.header.shard {
        let stem = format!("shard-{}-of-{}", s.index, s.count);
        write(&out.join(format!("{stem}.json")), &json(run)?)?;
        write(&out.join(format!("{stem}.timing.json")), &json(timing)?)?;
    } else {
        write(&out.join("worlds.json"), &json(run)?)?;
        write(
            &out.join("table1.md"),
            &format!("{banner}{}", report::markdown(config, run, &rows)),
        )?;
        write(&out.join("table1.csv"), &report::csv(config, &rows))?;
        write(&out.join("timing.json"), &json(timing)?)?;
    }
    Ok(format!("{banner}{}", report::console(config, &run.header, &rows)))
}

/// The fields in which two run headers differ, for merge's message.
fn header_differences(a: &RunHeader, b: &RunHeader) -> Vec<String> {
    let mut out = Vec::new();
    if a.protocol != b.protocol {
        out.push(format!("protocol ({} vs {})", a.protocol, b.protocol));
    }
    if a.split != b.split || a.seed != b.seed {
        out.push(format!(
            "split ({} seed {} vs {} seed {})",
            a.split.name(),
            a.seed,
            b.split.name(),
            b.seed
        ));
    }
    for (name, differs) in [
        ("format", a.format != b.format),
        ("eval config", a.config_toml != b.config_toml),
        ("worlds", a.worlds != b.worlds),
        ("rows", a.rows != b.rows),
        ("search config", a.search != b.search),
        ("engine config", a.engine_fnv != b.engine_fnv),
        ("scenarios config", a.scenarios_fnv != b.scenarios_fnv),
        ("policy files", a.policies_fnv != b.policies_fnv),
        ("tamp version", a.version != b.version),
    ] {
        if differs {
            out.push(name.into());
        }
    }
    out
}

/// FNV-1a over the shipped policy files (`*.safetensors` in `dir`, by name: name, length,
/// bytes), the run header's `policies_fnv`; "none" where `dir` cannot be read.
pub fn policies_fingerprint(dir: &Path) -> String {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return "none".into();
    };
    let mut files: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "safetensors"))
        .collect();
    files.sort();
    let mut bytes = Vec::new();
    for f in files {
        bytes.extend_from_slice(f.file_name().map_or(&[][..], |n| n.as_encoded_bytes()));
        let data = std::fs::read(&f).unwrap_or_default();
        bytes.extend_from_slice(&(data.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&data);
    }
    format!("{:016x}", stats::fnv1a(&bytes))
}

/// Reads the shard files in `inputs` (directories holding `shard-*-of-*.json`, or the files
/// themselves) and combines them into the run an unsharded evaluation would have produced.
pub fn merge(inputs: &[PathBuf]) -> anyhow::Result<(EvalConfig, RunFile, Timing)> {
    let mut files = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let rd = std::fs::read_dir(p).map_err(|e| BadInput(format!("{}: {e}", p.display())))?;
            let mut found: Vec<PathBuf> = rd
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
                    name.starts_with("shard-") && name.ends_with(".json") && !name.ends_with(".timing.json")
                })
                .collect();
            found.sort();
            files.extend(found);
        } else if p.is_file() {
            files.push(p.clone());
        } else {
            return Err(BadInput(format!("{}: no such file or directory", p.display())).into());
        }
    }
    if files.is_empty() {
        return Err(BadInput("eval merge: no shard files (shard-I-of-N.json) found".into()).into());
    }
    let mut shards: BTreeMap<u64, (PathBuf, RunFile)> = BTreeMap::new();
    let mut timing = Timing::default();
    let mut first: Option<(PathBuf, RunFile)> = None;
    for f in files {
        let text = std::fs::read_to_string(&f).map_err(|e| BadInput(format!("{}: {e}", f.display())))?;
        let value: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| BadInput(format!("{}: not a tamp eval shard file: {e}", f.display())))?;
        let format = value["header"]["format"].as_str().unwrap_or("");
        if format != FORMAT {
            return Err(BadInput(format!(
                "{}: format {format:?}, expected {FORMAT:?} (written by another version of tamp eval; run that shard again)",
                f.display()
            ))
            .into());
        }
        let run: RunFile = serde_json::from_value(value)
            .map_err(|e| BadInput(format!("{}: not a tamp eval shard file: {e}", f.display())))?;
        let shard = run.header.shard.ok_or_else(|| {
            BadInput(format!(
                "{}: not a shard file (no shard in its header)",
                f.display()
            ))
        })?;
        if run.header.partial {
            return Err(BadInput(format!(
                "{}: a partial shard (its run was stopped before every world finished; run that shard again)",
                f.display()
            ))
            .into());
        }
        if let Some((f0, r0)) = &first {
            let mut h = run.header.clone();
            h.shard = r0.header.shard;
            if h != r0.header || run.availability != r0.availability {
                let mut what = header_differences(&r0.header, &h);
                if run.availability != r0.availability {
                    what.push("row availability".into());
                }
                return Err(BadInput(format!(
                    "{} and {}: the shards are of different evaluations ({} differ)",
                    f0.display(),
                    f.display(),
                    what.join(", ")
                ))
                .into());
            }
            if shard.count != r0.header.shard.map_or(0, |s| s.count) {
                return Err(BadInput(format!(
                    "{} and {}: different shard counts",
                    f0.display(),
                    f.display()
                ))
                .into());
            }
        } else {
            first = Some((f.clone(), run.clone()));
        }
        if let Some((prev, _)) = shards.get(&shard.index) {
            return Err(BadInput(format!(
                "{} and {}: both hold shard {}",
                prev.display(),
                f.display(),
                shard.index
            ))
            .into());
        }
        let timing_path = f.with_file_name(format!("shard-{}-of-{}.timing.json", shard.index, shard.count));
        if let Ok(t) = std::fs::read_to_string(&timing_path)
            && let Ok(t) = serde_json::from_str::<Timing>(&t)
        {
            timing.total_s = timing.total_s.max(t.total_s);
            timing.threads += t.threads;
            for (k, v) in t.rows_s {
                *timing.rows_s.entry(k).or_default() += v;
            }
            timing.worlds_ms.extend(t.worlds_ms);
        }
        if let Some(o) = run
            .outcomes
            .iter()
            .find(|o| !shard.holds(o.world) || o.world >= run.header.worlds)
        {
            return Err(BadInput(format!(
                "{}: world {} ({} / {}) is not one of shard {}/{}'s worlds",
                f.display(),
                o.world,
                o.env,
                o.row,
                shard.index,
                shard.count
            ))
            .into());
        }
        shards.insert(shard.index, (f, run));
    }
    let (_, r0) = first.expect("at least one file");
    let count = r0.header.shard.map_or(0, |s| s.count);
    let missing: Vec<String> = (0..count)
        .filter(|i| !shards.contains_key(i))
        .map(|i| i.to_string())
        .collect();
    if !missing.is_empty() {
        return Err(BadInput(format!(
            "eval merge: missing shard(s) {} of {count}",
            missing.join(", ")
        ))
        .into());
    }
    let mut header = r0.header.clone();
    header.shard = None;
    let mut config = EvalConfig::parse(&header.config_toml, "the shards' eval config")
        .map_err(|e| BadInput(format!("{e:#}")))?;
    select(&mut config, &header.rows, Some(header.worlds))?;
    let env_at = |id: &str| config.envs.iter().position(|e| e.id == id);
    let row_at = |id: &str| config.rows.iter().position(|r| r.id == id);
    let mut outcomes: Vec<WorldOutcome> = shards.into_values().flat_map(|(_, r)| r.outcomes).collect();
    if let Some(o) = outcomes
        .iter()
        .find(|o| env_at(&o.env).is_none() || row_at(&o.row).is_none())
    {
        return Err(BadInput(format!(
            "eval merge: an outcome of unknown env/row {}/{}",
            o.env, o.row
        ))
        .into());
    }
    outcomes.sort_by_key(|o| (env_at(&o.env), row_at(&o.row), o.world));
    // Every available row has every world of every environment, once.
    for w in outcomes.windows(2) {
        if (&w[0].env, &w[0].row, w[0].world) == (&w[1].env, &w[1].row, w[1].world) {
            return Err(BadInput(format!(
                "eval merge: world {} of {} / {} is there twice",
                w[0].world, w[0].env, w[0].row
            ))
            .into());
        }
    }
    for env in &config.envs {
        for row in &config.rows {
            if r0
                .availability
                .iter()
                .any(|a| a.row == row.id && a.error.is_some())
            {
                continue;
            }
            let n = outcomes
                .iter()
                .filter(|o| o.env == env.id && o.row == row.id)
                .count() as u64;
            if n != header.worlds {
                return Err(BadInput(format!(
                    "eval merge: {} / {} has {n} of its {} worlds",
                    env.id, row.id, header.worlds
                ))
                .into());
            }
        }
    }
    Ok((
        config,
        RunFile {
            header,
            availability: r0.availability,
            outcomes,
        },
        timing,
    ))
}
