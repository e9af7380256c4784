//! `cargo xtask`: project tasks. The ablation grid (`ablate`) and its report come with the
//! experiment issue; the grid logic will live in the experiments crate, not here.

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

fn main() -> anyhow::Result<()> {
    match Cli::parse().command {
        Command::Ablate => {
            anyhow::bail!("`cargo xtask ablate` is not implemented yet: it needs the PINN and the experiment")
        }
    }
}
