//! `cargo run --release -p tamp-learners --example textbook -- ddpg|dqn CONFIG STEPS [SEED]`
use tamp_learners::{DdpgConfig, DqnConfig, textbook};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    let steps: u64 = a[3].parse()?;
    let seed: u64 = a.get(4).map(|s| s.parse()).transpose()?.unwrap_or(0);
    let r = if a[1] == "ddpg" {
        textbook::ddpg_pendulum(
            &DdpgConfig::from_toml_file(&a[2])?,
            steps,
            100,
            seed,
            -200.0,
            &mut (),
        )?
    } else {
        textbook::dqn_cartpole(
            &DqnConfig::from_toml_file(&a[2])?,
            steps,
            100,
            seed,
            475.0,
            &mut (),
        )?
    };
    println!("{r:?}");
    Ok(())
}
