//! tamp: the planner library (MCTS over options), evaluation harness and command line.

pub mod cli;
