//! `cargo xtask`: project tasks. The ablation grid (`ablate`) and its report come with the
//! experiment issue; the grid logic will live in the experiments crate, not here.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(name = "cargo xtask", about = "quadpinn project tasks", arg_required_else_help = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the ablation grid (not implemented yet: see the experiment issue)
    Ablate,
}

fn main() -> ExitCode {
    match Cli::parse().command {
        Command::Ablate => {
            eprintln!(
                "error: `cargo xtask ablate` is not implemented yet; `cargo run --release -- run` flies the baselines and the PINN controllers on one config"
            );
            ExitCode::FAILURE
        }
    }
}
