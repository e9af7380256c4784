//! `quadpinn`: the command-line program of the quadpinn workspace. This file is the dispatch; each
//! command is a module of [`cli`] with its options and glue.
// The doc comments below and in cli/ are clap's help text, written for a terminal: `[conditions]`
// and `<run-id>` there are text, not links or HTML.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

use anyhow::Result;
use clap::{Parser, Subcommand};

mod cli;

use cli::{fly, identify, learned, optbench, robust, run, simulate, tune};

#[derive(Parser)]
#[command(name = "quadpinn", version, about = "Quadcopter plant, PID/FOPID and physics-informed controllers")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The main job: fly the baselines and the PINN controllers on the config's trajectory, print the tables and write results/<run-id>/
    Run(run::RunArgs),
    /// Replay piecewise-constant rotor speed commands from a hover at the origin and write the trajectory
    Simulate(simulate::SimulateArgs),
    /// Fly a controller file along a trajectory and print the paper's error metrics
    Fly(fly::FlyArgs),
    /// Tune a controller file's gains (and FOPID orders) by coordinate search under the robustness constraint
    Tune(tune::TuneArgs),
    /// The robustness study: every controller under sensors + EKF, turbulence and model mismatch, over many seeds; tables and figures
    Robust(robust::RobustArgs),
    /// Fit a vehicle to flight logs (thrust map, drag; 95 % intervals; held-out errors) and write it as a vehicle file
    Identify(identify::IdentifyArgs),
    /// The loop from logs to better flight: a true vehicle flies training trajectories, its logs are identified and learned from, and the MPC on the nominal, identified and learned model flies held-out trajectories beside the other controllers
    LearnedMpc(learned::LearnedArgs),
    /// Minimize classical test functions with every optimizer from seeded random starts and print a Markdown table
    Optbench(optbench::OptbenchArgs),
}

fn main() {
    let result: Result<()> = match Cli::parse().command {
        Command::Run(args) => run::main(args),
        Command::Simulate(args) => simulate::main(args),
        Command::Fly(args) => fly::main(args),
        Command::Tune(args) => tune::main(args),
        Command::Robust(args) => robust::main(args),
        Command::Identify(args) => identify::main(args),
        Command::LearnedMpc(args) => learned::main(args),
        Command::Optbench(args) => optbench::main(args),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
