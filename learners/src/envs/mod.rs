//! Ports of gymnasium's textbook environments, used to validate the learners.

pub mod cartpole;
pub mod pendulum;

pub use cartpole::CartPole;
pub use pendulum::Pendulum;
