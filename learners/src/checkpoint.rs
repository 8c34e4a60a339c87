//! Checkpoint plumbing: atomic writes, named `f32` tensor files (safetensors), the manifest,
//! the PyTorch-layout export with metadata, and [`Mlp::from_safetensors`].
//!
//! A training checkpoint is a directory. Both engines write
//! * `replay.safetensors`: the replay buffer's filled prefix (`obs`, `act`, `reward`,
//!   `next_obs`, `discount`; head and length are in `state.json`);
//! * `state.json`, last: format tag, algorithm, config (including `engine`), dimensions and
//!   bounds, seed, step / update counters, update credit, the xoshiro generator, the OU noise
//!   (DDPG), the current observations, episode statistics, last losses, the environment's own
//!   state (when it provides one), and `files`, the manifest: size and FNV-1a-64 hash of every
//!   other file of this save.
//!
//! and then, per engine:
//! * `engine = "fast"`: `tensors.safetensors` with the networks and target networks in
//!   PyTorch naming (`actor.0.weight [out, in]`, ..., `critic_target.*`; DQN: `q.*`,
//!   `q_target.*`) and the Adam moments (`actor_adam_m.*`, `..._v.*`; DQN `adam_m.*`,
//!   `adam_v.*`); the Adam step counts are in `state.json`.
//! * `engine = "burn"`: burn's native burnpack files, recorded by burn's own recorder
//!   (`Module::into_record`, `ModuleOptimizer::to_record`, serialised to bytes and written
//!   atomically here): DDPG `actor.bpk`, `critic.bpk`, `actor_target.bpk`, `critic_target.bpk`,
//!   `actor_opt.bpk`, `critic_opt.bpk`; DQN `q.bpk`, `q_target.bpk`, `q_opt.bpk`. The network
//!   records carry burn's parameter ids, which key the optimiser records (Adam's step count and
//!   both moments per parameter), so a resumed optimiser continues exactly where it stopped.
//!   `state.json` also records each optimiser file's state-tensor count, because burn's
//!   `load_record` silently drops states it cannot rebuild; a count mismatch is an error.
//!
//! Why the fast engine does not use burnpack as well: burn's `OptimizerRecord` can only be
//! produced by a burn `ModuleOptimizer` that has stepped (its fields are private and keyed by
//! burn parameter ids), so the fast engine's own Adam moments cannot be written into it; its
//! networks alone could be, but then one checkpoint would mix two formats for no gain. The fast
//! engine's tensors stay plain safetensors, which Python reads directly.
//!
//! Every file is written to a temporary name, fsynced and renamed, and the directory is fsynced.
//! Each file is therefore either the old or the new version; `state.json` comes last and its
//! manifest names the exact bytes of the other files, so a checkpoint torn by a crash between
//! two renames, a truncated or corrupt file, or a file from another save is reported as an
//! [`Error::Checkpoint`] naming the file, never loaded silently and never a panic. (Checkpoints
//! written before the manifest existed load without that check.)

use std::collections::{BTreeMap, HashMap};
use std::io::Write;
use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::mlp::{Layer, Mlp, OutputActivation};

/// Write `bytes` to `path` atomically (temp file in the same directory, fsync, rename).
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let io = |e| Error::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io)?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp.{}", std::process::id()));
    {
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(bytes).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    if let Ok(d) = std::fs::File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Named `f32` tensors with shapes, in a deterministic order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TensorMap(pub BTreeMap<String, (Vec<usize>, Vec<f32>)>);

impl TensorMap {
    /// Insert a tensor.
    pub fn put(&mut self, name: impl Into<String>, shape: Vec<usize>, data: Vec<f32>) {
        self.0.insert(name.into(), (shape, data));
    }

    /// Take a tensor, checking its length and that every value is finite; the error names
    /// `file` and the tensor.
    pub fn take(&mut self, name: &str, len: usize, file: &Path) -> Result<Vec<f32>, Error> {
        let (_, v) = self.take_any(name, file)?;
        if v.len() != len {
            return Err(Error::checkpoint(
                file,
                format!(
                    "tensor `{name}` has {} values, expected {len} (network shape or config mismatch)",
                    v.len()
                ),
            ));
        }
        Ok(v)
    }

    /// Take a tensor, checking its shape (as the file's header states it) and that every
    /// value is finite.
    pub fn take_shaped(&mut self, name: &str, shape: &[usize], file: &Path) -> Result<Vec<f32>, Error> {
        let (s, v) = self.take_any(name, file)?;
        if s != shape {
            return Err(Error::checkpoint(
                file,
                format!("tensor `{name}` has shape {s:?}, expected {shape:?} (network shape mismatch)"),
            ));
        }
        Ok(v)
    }

    fn take_any(&mut self, name: &str, file: &Path) -> Result<(Vec<usize>, Vec<f32>), Error> {
        let (s, v) = self
            .0
            .remove(name)
            .ok_or_else(|| Error::checkpoint(file, format!("tensor `{name}` is missing")))?;
        if let Some(i) = v.iter().position(|x| !x.is_finite()) {
            return Err(Error::checkpoint(
                file,
                format!("tensor `{name}`: value {i} is {} (not finite)", v[i]),
            ));
        }
        Ok((s, v))
    }

    /// Serialise as safetensors with `metadata`.
    pub fn to_bytes(&self, metadata: Option<HashMap<String, String>>) -> Result<Vec<u8>, String> {
        let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = self
            .0
            .iter()
            .map(|(k, (s, v))| {
                (
                    k.clone(),
                    s.clone(),
                    v.iter().flat_map(|x| x.to_le_bytes()).collect(),
                )
            })
            .collect();
        let views = bytes
            .iter()
            .map(|(k, s, b)| {
                safetensors::tensor::TensorView::new(Dtype::F32, s.clone(), b).map(|v| (k.clone(), v))
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| e.to_string())?;
        safetensors::serialize(views, metadata).map_err(|e| e.to_string())
    }

    /// Read a safetensors file (`f32` tensors only) and its metadata.
    pub fn read(path: &Path) -> Result<(Self, HashMap<String, String>), Error> {
        let bytes = std::fs::read(path).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        Self::parse(&bytes, path)
    }

    /// Parse safetensors `bytes` read from `path` (named in errors).
    pub fn parse(bytes: &[u8], path: &Path) -> Result<(Self, HashMap<String, String>), Error> {
        let st = SafeTensors::deserialize(bytes)
            .map_err(|e| Error::checkpoint(path, format!("not a valid safetensors file: {e}")))?;
        let (_, meta) =
            SafeTensors::read_metadata(bytes).map_err(|e| Error::checkpoint(path, e.to_string()))?;
        let mut map = TensorMap::default();
        for (name, view) in st.tensors() {
            if view.dtype() != Dtype::F32 {
                return Err(Error::checkpoint(
                    path,
                    format!("tensor `{name}` is {:?}, expected F32", view.dtype()),
                ));
            }
            let data = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            map.put(name, view.shape().to_vec(), data);
        }
        Ok((map, meta.metadata().clone().unwrap_or_default()))
    }
}

/// Store `mlp` under `prefix` in PyTorch `nn.Sequential(Linear, ReLU, Linear, ...)` naming:
/// `prefix.0.weight [out, in]`, `prefix.0.bias`, `prefix.2.weight`, ...
pub fn put_mlp(map: &mut TensorMap, prefix: &str, mlp: &Mlp) {
    for (l, layer) in mlp.layers.iter().enumerate() {
        map.put(
            format!("{prefix}.{}.weight", 2 * l),
            vec![layer.out_dim, layer.in_dim],
            layer.weight.clone(),
        );
        map.put(
            format!("{prefix}.{}.bias", 2 * l),
            vec![layer.out_dim],
            layer.bias.clone(),
        );
    }
}

/// Read back an MLP stored by [`put_mlp`] with the given widths.
pub fn take_mlp(
    map: &mut TensorMap,
    prefix: &str,
    widths: &[usize],
    output: OutputActivation,
    file: &Path,
) -> Result<Mlp, Error> {
    let mut layers = Vec::new();
    for (l, w) in widths.windows(2).enumerate() {
        let (i, o) = (w[0], w[1]);
        let weight = map.take_shaped(&format!("{prefix}.{}.weight", 2 * l), &[o, i], file)?;
        let bias = map.take_shaped(&format!("{prefix}.{}.bias", 2 * l), &[o], file)?;
        layers.push(Layer {
            in_dim: i,
            out_dim: o,
            weight,
            bias,
        });
    }
    let out = *widths.last().unwrap_or(&0);
    Ok(Mlp {
        layers,
        output,
        out_scale: vec![1.0; out],
        out_offset: vec![0.0; out],
    })
}

/// Everything the export writes besides the weights.
#[derive(Clone, Debug, Default)]
pub struct ExportMeta {
    /// What each input column means, e.g. `"cos_theta,sin_theta,theta_dot"`.
    pub feature_layout: String,
    /// The command line that produced the policy.
    pub command: String,
    /// The training config, as JSON.
    pub config_json: String,
}

/// Write `mlp` to `path` as safetensors in PyTorch's layout under the name `net`
/// (`actor` or `q`): `net.0.weight [out, in]`, `net.0.bias`, `net.2.weight`, ...; metadata keys:
/// `format` (`tamp-mlp-v1`), `net`, `widths` (JSON list), `hidden_activation` (`relu`),
/// `output_activation` (`tanh`/`identity`), `action_scale`, `action_offset` (JSON lists; the
/// action is `offset + scale * tanh(z)`), `feature_layout`, `config`, `command`.
pub fn export_safetensors(mlp: &Mlp, net: &str, meta: &ExportMeta, path: &Path) -> Result<(), Error> {
    let mut map = TensorMap::default();
    put_mlp(&mut map, net, mlp);
    let j = |v: &dyn erased_json::Json| v.json();
    let mut md = HashMap::new();
    md.insert("format".into(), "tamp-mlp-v1".into());
    md.insert("net".into(), net.into());
    md.insert("widths".into(), j(&mlp.widths()));
    md.insert("hidden_activation".into(), "relu".into());
    md.insert(
        "output_activation".into(),
        match mlp.output {
            OutputActivation::Tanh => "tanh",
            OutputActivation::Identity => "identity",
        }
        .into(),
    );
    md.insert("action_scale".into(), j(&mlp.out_scale));
    md.insert("action_offset".into(), j(&mlp.out_offset));
    md.insert("feature_layout".into(), meta.feature_layout.clone());
    md.insert("config".into(), meta.config_json.clone());
    md.insert("command".into(), meta.command.clone());
    let bytes = map.to_bytes(Some(md)).map_err(|e| Error::checkpoint(path, e))?;
    atomic_write(path, &bytes)
}

mod erased_json {
    pub trait Json {
        fn json(&self) -> String;
    }
    impl<T: serde::Serialize> Json for T {
        fn json(&self) -> String {
            serde_json::to_string(self).unwrap_or_default()
        }
    }
}

impl Mlp {
    /// Load a policy written by [`export_safetensors`].
    pub fn from_safetensors(path: impl AsRef<Path>) -> Result<Mlp, Error> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|e| Error::Io {
            path: path.to_path_buf(),
            source: e,
        })?;
        Mlp::from_safetensors_bytes(&bytes, path)
    }

    /// [`Mlp::from_safetensors`] of a file's bytes (a policy compiled into a binary); `path`
    /// names it in errors.
    pub fn from_safetensors_bytes(bytes: &[u8], path: &Path) -> Result<Mlp, Error> {
        let (mut map, md) = TensorMap::parse(bytes, path)?;
        let get = |k: &str| {
            md.get(k)
                .ok_or_else(|| Error::checkpoint(path, format!("metadata key `{k}` is missing")))
        };
        let parse = |k: &str| -> Result<Vec<f64>, Error> {
            serde_json::from_str(get(k)?).map_err(|e| Error::checkpoint(path, format!("metadata `{k}`: {e}")))
        };
        if get("format")? != "tamp-mlp-v1" {
            return Err(Error::checkpoint(
                path,
                format!("unknown format `{}`", get("format")?),
            ));
        }
        let net = get("net")?.clone();
        let widths: Vec<usize> = parse("widths")?.into_iter().map(|w| w as usize).collect();
        if widths.len() < 2 {
            return Err(Error::checkpoint(
                path,
                "metadata `widths` needs at least two entries",
            ));
        }
        let output = match get("output_activation")?.as_str() {
            "tanh" => OutputActivation::Tanh,
            "identity" => OutputActivation::Identity,
            o => {
                return Err(Error::checkpoint(
                    path,
                    format!("unknown output_activation `{o}`"),
                ));
            }
        };
        let mut mlp = take_mlp(&mut map, &net, &widths, output, path)?;
        let out = mlp.out_dim();
        let scale: Vec<f32> = parse("action_scale")?.into_iter().map(|v| v as f32).collect();
        let offset: Vec<f32> = parse("action_offset")?.into_iter().map(|v| v as f32).collect();
        if scale.len() != out || offset.len() != out {
            return Err(Error::checkpoint(
                path,
                "action_scale/action_offset length differs from the output width",
            ));
        }
        if scale.iter().chain(&offset).any(|v| !v.is_finite()) {
            return Err(Error::checkpoint(
                path,
                "metadata action_scale/action_offset has a value that is not finite",
            ));
        }
        mlp.out_scale = scale;
        mlp.out_offset = offset;
        Ok(mlp)
    }
}

/// The `format` tag of every learner checkpoint's `state.json`.
pub(crate) const STATE_FORMAT: &str = "tamp-learners-checkpoint-v1";

/// Reads `dir/state.json` of a checkpoint of `algo` ("ddpg", "dqn"; `name` in messages): the
/// parsed state, or an error naming the file (missing, corrupt, another format or algorithm).
pub(crate) fn read_state<T: serde::de::DeserializeOwned>(
    dir: &Path,
    algo: &str,
    name: &str,
) -> Result<T, Error> {
    let state_p = dir.join(STATE);
    let text = std::fs::read(&state_p).map_err(|e| Error::Io {
        path: state_p.clone(),
        source: e,
    })?;
    let v: serde_json::Value = serde_json::from_slice(&text)
        .map_err(|e| Error::checkpoint(&state_p, format!("corrupt state: {e}")))?;
    let (format, found) = (
        v["format"].as_str().unwrap_or("?"),
        v["algo"].as_str().unwrap_or("?"),
    );
    if format != STATE_FORMAT || found != algo {
        return Err(Error::checkpoint(
            &state_p,
            format!("not a {name} checkpoint (format `{format}`, algo `{found}`)"),
        ));
    }
    serde_json::from_value(v).map_err(|e| Error::checkpoint(&state_p, format!("corrupt state: {e}")))
}

/// Writes `state` as `dir/state.json`, the checkpoint's last file.
pub(crate) fn write_state<T: Serialize>(dir: &Path, state: &T) -> Result<(), Error> {
    let state_p = dir.join(STATE);
    let json = serde_json::to_vec_pretty(state).map_err(|e| Error::checkpoint(&state_p, e.to_string()))?;
    atomic_write(&state_p, &json)
}

/// `state.json`: counters, generator, noise, environment state, manifest (written last).
pub const STATE: &str = "state.json";
/// The fast engine's networks and Adam moments.
pub const TENSORS: &str = "tensors.safetensors";
/// The replay buffer.
pub const REPLAY: &str = "replay.safetensors";

/// The paths of [`STATE`], [`TENSORS`] and [`REPLAY`] inside a checkpoint directory.
pub fn files(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    (dir.join(STATE), dir.join(TENSORS), dir.join(REPLAY))
}

/// 64-bit FNV-1a of `bytes` (the checkpoint manifest's integrity check; not cryptographic).
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for &b in bytes {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// One entry of the manifest in `state.json`: what a checkpoint file must be.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileSum {
    /// Length in bytes.
    pub bytes: u64,
    /// [`fnv1a64`] of the contents, as 16 lower-case hex digits.
    pub fnv1a64: String,
}

impl FileSum {
    /// The entry for `bytes`.
    pub fn of(bytes: &[u8]) -> Self {
        Self {
            bytes: bytes.len() as u64,
            fnv1a64: format!("{:016x}", fnv1a64(bytes)),
        }
    }
}

/// File name -> [`FileSum`] of every checkpoint file besides `state.json`.
pub type Manifest = BTreeMap<String, FileSum>;

/// Writes the files of one checkpoint into `dir` atomically and collects their [`Manifest`]
/// (which then goes into `state.json`, written last).
pub(crate) struct CheckpointWriter<'a> {
    dir: &'a Path,
    pub(crate) manifest: Manifest,
}

impl<'a> CheckpointWriter<'a> {
    pub(crate) fn new(dir: &'a Path) -> Self {
        Self {
            dir,
            manifest: Manifest::new(),
        }
    }

    /// Write `dir/name` atomically and record it in the manifest.
    pub(crate) fn write(&mut self, name: &str, bytes: &[u8]) -> Result<(), Error> {
        atomic_write(&self.dir.join(name), bytes)?;
        self.manifest.insert(name.to_string(), FileSum::of(bytes));
        Ok(())
    }
}

/// Read `dir/name` and check it against `manifest` (an empty manifest, as in checkpoints written
/// before the manifest existed, skips the check). A missing file, or one whose size or hash
/// differs from what `state.json` recorded (corrupt, truncated, or left from another save), is an
/// [`Error::Checkpoint`] naming the file.
pub(crate) fn read_checked(dir: &Path, name: &str, manifest: &Manifest) -> Result<(PathBuf, Vec<u8>), Error> {
    let path = dir.join(name);
    let bytes = match std::fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(Error::checkpoint(
                &path,
                "file is missing (incomplete checkpoint directory)",
            ));
        }
        Err(e) => return Err(Error::Io { path, source: e }),
    };
    if !manifest.is_empty() {
        let want = manifest
            .get(name)
            .ok_or_else(|| Error::checkpoint(&path, "file is not listed in state.json's manifest"))?;
        let got = FileSum::of(&bytes);
        if got != *want {
            return Err(Error::checkpoint(
                &path,
                format!(
                    "file has {} bytes (FNV-1a {}), state.json expects {} bytes (FNV-1a {}): \
                     corrupt, truncated or from another save",
                    got.bytes, got.fnv1a64, want.bytes, want.fnv1a64
                ),
            ));
        }
    }
    Ok((path, bytes))
}
