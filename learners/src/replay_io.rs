//! Replay buffers in checkpoints (safetensors arrays).

use std::path::Path;

use crate::Error;
use crate::checkpoint::TensorMap;
use crate::replay::ReplayBuffer;

pub(crate) fn to_bytes(rb: &ReplayBuffer) -> Result<Vec<u8>, String> {
    let mut m = TensorMap::default();
    let (c, o, a) = (rb.capacity, rb.obs_dim, rb.act_dim);
    // Only the filled prefix is stored (slots >= len are unused until the buffer wraps).
    let l = rb.len;
    m.put("obs", vec![l, o], rb.obs[..l * o].to_vec());
    m.put("act", vec![l, a], rb.act[..l * a].to_vec());
    m.put("reward", vec![l], rb.reward[..l].to_vec());
    m.put("next_obs", vec![l, o], rb.next_obs[..l * o].to_vec());
    m.put("discount", vec![l], rb.discount[..l].to_vec());
    let _ = c;
    m.to_bytes(None)
}

/// The replay buffer stored in `bytes` (read from `path`, which errors name).
pub(crate) fn from_bytes(
    bytes: &[u8],
    path: &Path,
    head: usize,
    len: usize,
    like: &ReplayBuffer,
) -> Result<ReplayBuffer, Error> {
    let (mut m, _) = TensorMap::parse(bytes, path)?;
    let mut rb = ReplayBuffer::new(like.capacity, like.obs_dim, like.act_dim);
    if len > rb.capacity || head >= rb.capacity {
        return Err(Error::checkpoint(
            path,
            format!(
                "replay len {len} / head {head} exceed the capacity {}",
                rb.capacity
            ),
        ));
    }
    let (o, a) = (rb.obs_dim, rb.act_dim);
    rb.obs[..len * o].copy_from_slice(&m.take("obs", len * o, path)?);
    rb.act[..len * a].copy_from_slice(&m.take("act", len * a, path)?);
    rb.reward[..len].copy_from_slice(&m.take("reward", len, path)?);
    rb.next_obs[..len * o].copy_from_slice(&m.take("next_obs", len * o, path)?);
    rb.discount[..len].copy_from_slice(&m.take("discount", len, path)?);
    rb.head = head;
    rb.len = len;
    Ok(rb)
}
