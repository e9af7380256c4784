//! `quadpinn optbench`: the optimizer table of experiments::optbench.

use std::time::Instant;

use anyhow::{Result, bail};

#[derive(clap::Args)]
pub struct OptbenchArgs {
    /// Random starts per function
    #[arg(long, default_value_t = 20)]
    starts: usize,
    /// Step budget per run
    #[arg(long, default_value_t = 20_000)]
    max_steps: usize,
    /// Loss at which a run counts as solved
    #[arg(long, default_value_t = 1e-8)]
    tol: f64,
    /// Base seed of the random starts
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

pub fn main(args: OptbenchArgs) -> Result<()> {
    if args.starts == 0 || args.max_steps == 0 {
        bail!("`--starts` and `--max-steps` must be at least 1 (got {} and {})", args.starts, args.max_steps);
    }
    if !(args.tol.is_finite() && args.tol > 0.0) {
        bail!("`--tol` = {} is invalid: expected a finite number > 0", args.tol);
    }
    let cfg = experiments::optbench::OptBenchConfig {
        starts: args.starts,
        max_steps: args.max_steps,
        tol: args.tol,
        seed: args.seed,
    };
    let start = Instant::now();
    let rows = experiments::optbench::run(&cfg);
    print!("{}", experiments::optbench::to_markdown(&rows));
    eprintln!(
        "{} runs in {:.1} s",
        rows.iter().map(|r| r.runs).sum::<usize>(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
