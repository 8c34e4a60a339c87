//! The burn reference: the same networks and updates as the fast path, written with burn 0.22's
//! tensors, autodiff and Adam on the pure-Rust `flex` CPU backend.
//!
//! Overhead cuts (measured in `learners/PERF.md`): target networks and TD targets run on the
//! inner (non-autodiff) backend (`Module::valid`, `Tensor::inner`), the losses are written with
//! few tensor ops, and soft target updates operate on inner tensors only.

use std::collections::BTreeMap;
use std::path::Path;

use burn::module::{Module, Param};
use burn::nn::{Linear, LinearConfig};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer, OptimizerRecord};
use burn::store::ModuleRecord;
use burn::tensor::activation::{relu, tanh};
use burn::tensor::{Bytes, Device, Int, Tensor, TensorData};

use crate::Error;
use crate::checkpoint::{self, Manifest};
use crate::mlp::{Layer, Mlp, OutputActivation};
use crate::replay::Batch;

/// The autodiff flex device the learners train on.
pub fn train_device() -> Device {
    Device::flex().autodiff()
}

/// A ReLU MLP as a burn module (the output activation is applied by the caller).
#[derive(Module, Debug)]
pub struct BurnMlp {
    /// Affine layers, input first (burn layout: weight `[in, out]`).
    pub layers: Vec<Linear>,
}

impl BurnMlp {
    /// Freshly initialised (burn's default `Linear` init) with widths `[in, hidden..., out]`.
    pub fn new(widths: &[usize], device: &Device) -> Self {
        let layers = widths
            .windows(2)
            .map(|w| LinearConfig::new(w[0], w[1]).init(device))
            .collect();
        Self { layers }
    }

    /// The same weights as `mlp`.
    pub fn from_mlp(mlp: &Mlp, device: &Device) -> Self {
        let layers = mlp
            .layers
            .iter()
            .map(|l| {
                // PyTorch `[out, in]` -> burn `[in, out]`.
                let mut w = vec![0.0f32; l.weight.len()];
                for j in 0..l.out_dim {
                    for k in 0..l.in_dim {
                        w[k * l.out_dim + j] = l.weight[j * l.in_dim + k];
                    }
                }
                let weight = Tensor::<2>::from_data(TensorData::new(w, [l.in_dim, l.out_dim]), device);
                let bias = Tensor::<1>::from_data(TensorData::new(l.bias.clone(), [l.out_dim]), device);
                Linear {
                    weight: Param::from_tensor(weight),
                    bias: Some(Param::from_tensor(bias)),
                }
            })
            .collect();
        Self { layers }
    }

    /// Export to the plain MLP (weights transposed to PyTorch's `[out, in]`).
    pub fn to_mlp(&self, output: OutputActivation, low_high: Option<(&[f32], &[f32])>) -> Mlp {
        let layers = self
            .layers
            .iter()
            .map(|lin| {
                let w = lin.weight.val();
                let [i, o] = w.dims();
                let w: Vec<f32> = w.into_data().try_to_vec::<f32>().unwrap_or_default();
                let mut weight = vec![0.0f32; i * o];
                for k in 0..i {
                    for j in 0..o {
                        weight[j * i + k] = w[k * o + j];
                    }
                }
                let bias = match &lin.bias {
                    Some(b) => b.val().into_data().try_to_vec::<f32>().unwrap_or_default(),
                    None => vec![0.0; o],
                };
                Layer {
                    in_dim: i,
                    out_dim: o,
                    weight,
                    bias,
                }
            })
            .collect::<Vec<_>>();
        let out = layers.last().map_or(0, |l: &Layer| l.out_dim);
        let mut mlp = Mlp {
            layers,
            output,
            out_scale: vec![1.0; out],
            out_offset: vec![0.0; out],
        };
        if let Some((lo, hi)) = low_high {
            mlp.set_bounds(lo, hi);
        }
        mlp
    }

    /// Pre-activation output `[B, out]` (ReLU between layers, nothing after the last).
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let n = self.layers.len();
        let mut x = x;
        for (l, lin) in self.layers.iter().enumerate() {
            x = lin.forward(x);
            if l + 1 < n {
                x = relu(x);
            }
        }
        x
    }
}

/// `target <- tau * online + (1 - tau) * target`, on the inner backend.
pub fn soft_update(target: BurnMlp, online: &BurnMlp, tau: f32) -> BurnMlp {
    let layers = target
        .layers
        .into_iter()
        .zip(&online.layers)
        .map(|(t, s)| {
            let w = s.weight.val().inner().mul_scalar(tau) + t.weight.val().mul_scalar(1.0 - tau);
            let bias = match (t.bias, &s.bias) {
                (Some(tb), Some(sb)) => Some(Param::from_tensor(
                    sb.val().inner().mul_scalar(tau) + tb.val().mul_scalar(1.0 - tau),
                )),
                _ => None,
            };
            Linear {
                weight: Param::from_tensor(w),
                bias,
            }
        })
        .collect();
    BurnMlp { layers }
}

fn t2(v: &[f32], rows: usize, cols: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), [rows, cols]), device)
}

/// Adam settings shared by both paths.
#[derive(Clone, Copy, Debug)]
pub struct AdamSettings {
    /// Learning rate.
    pub lr: f32,
    /// First-moment decay.
    pub beta_1: f32,
    /// Second-moment decay.
    pub beta_2: f32,
    /// Stability term.
    pub epsilon: f32,
}

fn adam(s: AdamSettings) -> ModuleOptimizer {
    AdamConfig::new()
        .with_beta_1(s.beta_1)
        .with_beta_2(s.beta_2)
        .with_epsilon(s.epsilon)
        .init()
}

/// DDPG's four networks and two optimisers in burn.
pub struct BurnDdpg {
    /// Actor (autodiff).
    pub actor: BurnMlp,
    /// Critic `Q([s, a])` (autodiff).
    pub critic: BurnMlp,
    /// Target actor (inner backend).
    pub actor_target: BurnMlp,
    /// Target critic (inner backend).
    pub critic_target: BurnMlp,
    actor_opt: ModuleOptimizer,
    critic_opt: ModuleOptimizer,
    actor_lr: f32,
    critic_lr: f32,
    preactivation_l2: f32,
    scale: Vec<f32>,
    offset: Vec<f32>,
    /// `(scale, offset)` as `[1, act_dim]` tensors on the autodiff and the inner device.
    affine: [(Tensor<2>, Tensor<2>); 2],
    device: Device,
}

impl BurnDdpg {
    /// From plain networks (so both paths can start from identical weights).
    pub fn new(actor: &Mlp, critic: &Mlp, actor_adam: AdamSettings, critic_adam: AdamSettings) -> Self {
        let device = train_device();
        let a = BurnMlp::from_mlp(actor, &device);
        let c = BurnMlp::from_mlp(critic, &device);
        let k = actor.out_scale.len();
        let row = |v: &[f32], d: &Device| t2(v, 1, k, d);
        let inner = device.clone().inner();
        let affine = [
            (row(&actor.out_scale, &device), row(&actor.out_offset, &device)),
            (row(&actor.out_scale, &inner), row(&actor.out_offset, &inner)),
        ];
        Self {
            affine,
            actor_target: a.valid(),
            critic_target: c.valid(),
            actor: a,
            critic: c,
            actor_opt: adam(actor_adam),
            critic_opt: adam(critic_adam),
            actor_lr: actor_adam.lr,
            critic_lr: critic_adam.lr,
            preactivation_l2: 0.0,
            scale: actor.out_scale.clone(),
            offset: actor.out_offset.clone(),
            device,
        }
    }

    /// With the actor penalty `preactivation_l2 * mean(z^2)` on its pre-tanh outputs z
    /// (`DdpgConfig::preactivation_l2`).
    pub fn with_preactivation_l2(mut self, preactivation_l2: f32) -> Self {
        self.preactivation_l2 = preactivation_l2;
        self
    }

    fn act(&self, net: &BurnMlp, s: Tensor<2>, inner: bool) -> Tensor<2> {
        let (scale, offset) = self.affine[inner as usize].clone();
        tanh(net.forward(s)) * scale + offset
    }

    /// One DDPG update (critic, then actor against the updated critic, then both soft target
    /// updates). Returns `(critic_loss, actor_loss)`.
    pub fn update(&mut self, b: &Batch, tau: f32) -> (f32, f32) {
        let n = b.reward.len();
        let od = b.obs.len() / n.max(1);
        let ad = b.act.len() / n.max(1);
        let inner = self.device.clone().inner();
        // TD target without autodiff.
        let s2 = t2(&b.next_obs, n, od, &inner);
        let a2 = self.act(&self.actor_target, s2.clone(), true);
        let q2 = self.critic_target.forward(Tensor::cat(vec![s2, a2], 1));
        let y = t2(&b.reward, n, 1, &inner) + t2(&b.discount, n, 1, &inner) * q2;
        // Critic.
        let s = t2(&b.obs, n, od, &self.device);
        let a = t2(&b.act, n, ad, &self.device);
        let q = self.critic.forward(Tensor::cat(vec![s.clone(), a], 1));
        let closs = (q - y.autodiff()).square().mean();
        let closs_v = closs.clone().inner().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(closs.backward(), &self.critic);
        self.critic = self
            .critic_opt
            .step(f64::from(self.critic_lr), self.critic.clone(), grads);
        // Actor.
        let (scale, offset) = self.affine[0].clone();
        let z = self.actor.forward(s.clone());
        let a_pi = tanh(z.clone()) * scale + offset;
        let mut aloss = -self.critic.forward(Tensor::cat(vec![s, a_pi], 1)).mean();
        if self.preactivation_l2 > 0.0 {
            aloss = aloss + z.square().mean() * self.preactivation_l2;
        }
        let aloss_v = aloss.clone().inner().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(aloss.backward(), &self.actor);
        self.actor = self
            .actor_opt
            .step(f64::from(self.actor_lr), self.actor.clone(), grads);
        // Targets.
        let at = std::mem::replace(&mut self.actor_target, BurnMlp { layers: vec![] });
        self.actor_target = soft_update(at, &self.actor, tau);
        let ct = std::mem::replace(&mut self.critic_target, BurnMlp { layers: vec![] });
        self.critic_target = soft_update(ct, &self.critic, tau);
        (closs_v, aloss_v)
    }

    /// The actor as a plain MLP.
    pub fn actor_mlp(&self) -> Mlp {
        let mut m = self.actor.to_mlp(OutputActivation::Tanh, None);
        m.out_scale = self.scale.clone();
        m.out_offset = self.offset.clone();
        m
    }

    /// The critic as a plain MLP.
    pub fn critic_mlp(&self) -> Mlp {
        self.critic.to_mlp(OutputActivation::Identity, None)
    }

    /// Target networks as plain MLPs `(actor, critic)`.
    pub fn target_mlps(&self) -> (Mlp, Mlp) {
        let mut a = self.actor_target.to_mlp(OutputActivation::Tanh, None);
        a.out_scale = self.scale.clone();
        a.out_offset = self.offset.clone();
        (a, self.critic_target.to_mlp(OutputActivation::Identity, None))
    }

    /// The four networks and two Adam states as burnpack files (burn's own recorder, in memory;
    /// `dir` only names the files in errors): `actor.bpk`, `critic.bpk`, `actor_target.bpk`,
    /// `critic_target.bpk`, `actor_opt.bpk`, `critic_opt.bpk`.
    pub fn to_burnpack(&self, dir: &Path) -> Result<Vec<BurnFile>, Error> {
        Ok(vec![
            module_file(dir, "actor.bpk", &self.actor)?,
            module_file(dir, "critic.bpk", &self.critic)?,
            module_file(dir, "actor_target.bpk", &self.actor_target)?,
            module_file(dir, "critic_target.bpk", &self.critic_target)?,
            optimizer_file(dir, "actor_opt.bpk", &self.actor_opt)?,
            optimizer_file(dir, "critic_opt.bpk", &self.critic_opt)?,
        ])
    }

    /// Write [`BurnDdpg::to_burnpack`]'s files into `dir` (each atomically).
    pub fn save(&self, dir: &Path) -> Result<(), Error> {
        for f in self.to_burnpack(dir)? {
            checkpoint::atomic_write(&dir.join(f.name), &f.bytes)?;
        }
        Ok(())
    }

    /// Restore networks and optimiser states from the files [`BurnDdpg::to_burnpack`] wrote
    /// (checked against `manifest`; `optimizer_tensors` holds the recorded state-tensor counts).
    /// The parameter ids come back with the networks, so the Adam states (keyed by id) attach to
    /// the same parameters as before the save.
    pub fn load_burnpack(
        &mut self,
        dir: &Path,
        manifest: &Manifest,
        optimizer_tensors: &BTreeMap<String, usize>,
    ) -> Result<(), Error> {
        self.actor = load_module(dir, "actor.bpk", manifest, &self.actor)?;
        self.critic = load_module(dir, "critic.bpk", manifest, &self.critic)?;
        self.actor_target = load_module(dir, "actor_target.bpk", manifest, &self.actor_target)?;
        self.critic_target = load_module(dir, "critic_target.bpk", manifest, &self.critic_target)?;
        self.actor_opt = load_optimizer(dir, "actor_opt.bpk", manifest, optimizer_tensors, &self.actor_opt)?;
        self.critic_opt = load_optimizer(
            dir,
            "critic_opt.bpk",
            manifest,
            optimizer_tensors,
            &self.critic_opt,
        )?;
        Ok(())
    }
}

/// One file of a burn-engine checkpoint, recorded by burn's own recorder (burnpack format).
#[derive(Clone, Debug)]
pub struct BurnFile {
    /// File name inside the checkpoint directory.
    pub name: &'static str,
    /// The burnpack bytes.
    pub bytes: Vec<u8>,
    /// For an optimiser record, the number of state tensors it holds. `state.json` keeps it and
    /// loading checks it, because burn's `load_record` silently drops states it cannot rebuild.
    pub optimizer_tensors: Option<usize>,
}

fn module_file(dir: &Path, name: &'static str, m: &BurnMlp) -> Result<BurnFile, Error> {
    let bytes = m
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| Error::checkpoint(&dir.join(name), e.to_string()))?;
    Ok(BurnFile {
        name,
        bytes: bytes.to_vec(),
        optimizer_tensors: None,
    })
}

fn optimizer_file(dir: &Path, name: &'static str, o: &ModuleOptimizer) -> Result<BurnFile, Error> {
    let record = o.to_record();
    let n = record.len();
    let bytes = record
        .into_bytes()
        .map_err(|e| Error::checkpoint(&dir.join(name), e.to_string()))?;
    Ok(BurnFile {
        name,
        bytes: bytes.to_vec(),
        optimizer_tensors: Some(n),
    })
}

/// `template` with the parameters (values and ids) of the burnpack file `dir/name`; burn
/// validates names and shapes (a record from another network shape is an error, not a panic).
fn load_module(dir: &Path, name: &str, manifest: &Manifest, template: &BurnMlp) -> Result<BurnMlp, Error> {
    let (path, bytes) = checkpoint::read_checked(dir, name, manifest)?;
    let bad =
        |e: burn::store::RecordError| Error::checkpoint(&path, format!("not a usable burnpack network: {e}"));
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes)).map_err(bad)?;
    template.clone().try_load_record(record).map_err(bad)
}

/// `template`'s optimiser with the state of the burnpack file `dir/name`.
fn load_optimizer(
    dir: &Path,
    name: &str,
    manifest: &Manifest,
    counts: &BTreeMap<String, usize>,
    template: &ModuleOptimizer,
) -> Result<ModuleOptimizer, Error> {
    let (path, bytes) = checkpoint::read_checked(dir, name, manifest)?;
    let want = *counts.get(name).ok_or_else(|| {
        Error::checkpoint(
            &path,
            "state.json records no optimiser tensor count for this file",
        )
    })?;
    let record = OptimizerRecord::from_bytes(Bytes::from_bytes_vec(bytes))
        .map_err(|e| Error::checkpoint(&path, format!("not a usable burnpack optimiser record: {e}")))?;
    let got = record.len();
    if got != want {
        return Err(Error::checkpoint(
            &path,
            format!("optimiser record holds {got} state tensors, state.json recorded {want}"),
        ));
    }
    // burn expects well-formed records here (it `expect`s parameter ids); a file that passed the
    // manifest check is one we wrote, but an old or hand-made one must not abort the process.
    let loaded = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        template.clone().load_record(record)
    }))
    .map_err(|_| {
        Error::checkpoint(
            &path,
            "burn could not rebuild the optimiser state from this record",
        )
    })?;
    let rebuilt = loaded.to_record().len();
    if rebuilt != got {
        return Err(Error::checkpoint(
            &path,
            format!(
                "burn rebuilt only {rebuilt} of the record's {got} optimiser state tensors \
                 (a record of another optimiser or burn version)"
            ),
        ));
    }
    Ok(loaded)
}

/// Double-DQN's online and target Q-networks and optimiser in burn.
pub struct BurnDqn {
    /// Online network (autodiff).
    pub q: BurnMlp,
    /// Target network (inner backend).
    pub q_target: BurnMlp,
    opt: ModuleOptimizer,
    lr: f32,
    device: Device,
}

impl BurnDqn {
    /// From a plain network.
    pub fn new(q: &Mlp, s: AdamSettings) -> Self {
        let device = train_device();
        let q = BurnMlp::from_mlp(q, &device);
        Self {
            q_target: q.valid(),
            q,
            opt: adam(s),
            lr: s.lr,
            device,
        }
    }

    /// One double-DQN update with the Huber loss (delta 1); `b.act` holds action indices.
    pub fn update(&mut self, b: &Batch) -> f32 {
        let n = b.reward.len();
        let od = b.obs.len() / n.max(1);
        let inner = self.device.clone().inner();
        let s2 = t2(&b.next_obs, n, od, &inner);
        let a_star = self.q.valid().forward(s2.clone()).argmax(1);
        let q2 = self.q_target.forward(s2).gather(1, a_star);
        let y = t2(&b.reward, n, 1, &inner) + t2(&b.discount, n, 1, &inner) * q2;
        let idx: Vec<i64> = b.act.iter().map(|a| *a as i64).collect();
        let idx = Tensor::<2, Int>::from_data(TensorData::new(idx, [n, 1]), &self.device);
        let q = self.q.forward(t2(&b.obs, n, od, &self.device)).gather(1, idx);
        let d = q - y.autodiff();
        // Huber(d) = 0.5 c^2 + (|d| - c) with c = min(|d|, 1).
        let abs = d.abs();
        let c = abs.clone().clamp_max(1.0);
        let loss = (c.clone().square().mul_scalar(0.5) + abs - c).mean();
        let lv = loss.clone().inner().into_scalar::<f32>();
        let grads = GradientsParams::from_grads(loss.backward(), &self.q);
        self.q = self.opt.step(f64::from(self.lr), self.q.clone(), grads);
        lv
    }

    /// `target <- online`.
    pub fn hard_update(&mut self) {
        self.q_target = self.q.valid();
    }

    /// Online network as a plain MLP.
    pub fn q_mlp(&self) -> Mlp {
        self.q.to_mlp(OutputActivation::Identity, None)
    }

    /// Target network as a plain MLP.
    pub fn target_mlp(&self) -> Mlp {
        self.q_target.to_mlp(OutputActivation::Identity, None)
    }

    /// Networks and Adam state as burnpack files: `q.bpk`, `q_target.bpk`, `q_opt.bpk` (see
    /// [`BurnDdpg::to_burnpack`]).
    pub fn to_burnpack(&self, dir: &Path) -> Result<Vec<BurnFile>, Error> {
        Ok(vec![
            module_file(dir, "q.bpk", &self.q)?,
            module_file(dir, "q_target.bpk", &self.q_target)?,
            optimizer_file(dir, "q_opt.bpk", &self.opt)?,
        ])
    }

    /// Restore from [`BurnDqn::to_burnpack`]'s files (see [`BurnDdpg::load_burnpack`]).
    pub fn load_burnpack(
        &mut self,
        dir: &Path,
        manifest: &Manifest,
        optimizer_tensors: &BTreeMap<String, usize>,
    ) -> Result<(), Error> {
        self.q = load_module(dir, "q.bpk", manifest, &self.q)?;
        self.q_target = load_module(dir, "q_target.bpk", manifest, &self.q_target)?;
        self.opt = load_optimizer(dir, "q_opt.bpk", manifest, optimizer_tensors, &self.opt)?;
        Ok(())
    }
}
