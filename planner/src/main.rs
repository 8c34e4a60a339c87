//! The `tamp` command: a thin layer over the `tamp` library (argument parsing, progress bars,
//! signals, printing); `cli/` holds one file per subcommand.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
