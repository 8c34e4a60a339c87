//! `make_checkpoint DIR`: a short DDPG Pendulum run that leaves a checkpoint in DIR (for trying
//! `tamp export`).
use tamp_learners::envs::Pendulum;
use tamp_learners::{Ddpg, DdpgConfig};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).ok_or("usage: make_checkpoint DIR")?;
    let cfg = DdpgConfig {
        warmup_steps: 200,
        ..Default::default()
    };
    let mut agent = Ddpg::new(cfg, 3, 1, &[-2.0], &[2.0], 0)?;
    agent.set_checkpoint_dir(Some(dir.into()));
    agent.train(&mut Pendulum::new(1), 1_000, &mut ())?;
    Ok(())
}
