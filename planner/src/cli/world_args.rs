//! Arguments shared by every subcommand that builds road worlds.

use std::path::PathBuf;
use std::sync::Arc;

use clap::Args;
use tamp_engine::{EngineConfig, ScenarioConfig, ScenarioSet, TrafficScenario};

use crate::cli::BadInput;

#[derive(Args, Debug, Clone)]
pub struct WorldArgs {
    /// Engine config (TOML); default: the embedded configs/engine.toml.
    #[arg(long, value_name = "FILE")]
    pub engine_config: Option<PathBuf>,
    /// Scenario definitions (TOML); default: the embedded configs/scenarios.toml.
    #[arg(long, value_name = "FILE")]
    pub scenarios: Option<PathBuf>,
}

impl WorldArgs {
    pub fn engine(&self) -> anyhow::Result<EngineConfig> {
        match &self.engine_config {
            Some(path) => EngineConfig::from_file(path).map_err(|e| BadInput(e.to_string()).into()),
            None => Ok(EngineConfig::default()),
        }
    }

    pub fn scenario_set(&self) -> anyhow::Result<ScenarioSet> {
        match &self.scenarios {
            Some(path) => ScenarioSet::from_file(path).map_err(|e| BadInput(e.to_string()).into()),
            None => Ok(ScenarioSet::default()),
        }
    }

    pub fn scenario(&self, name: &str) -> anyhow::Result<ScenarioConfig> {
        let set = self.scenario_set()?;
        set.get(name).cloned().map_err(|e| BadInput(e).into())
    }

    pub fn generator(&self, name: &str) -> anyhow::Result<Arc<TrafficScenario>> {
        Ok(Arc::new(TrafficScenario::new(self.scenario(name)?)))
    }
}

/// Worker threads at most (more only costs: a thread per core is the speed).
pub const MAX_THREADS: usize = 256;

/// Runs `f` on a rayon pool of `threads` workers (all cores when `None`).
pub fn with_threads<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> anyhow::Result<T> {
    match threads {
        Some(n) if n == 0 || n > MAX_THREADS => {
            Err(BadInput(format!("--threads must be in 1..={MAX_THREADS}, got {n}")).into())
        }
        Some(n) => Ok(rayon::ThreadPoolBuilder::new().num_threads(n).build()?.install(f)),
        None => Ok(f()),
    }
}
