//! The optimizer table on classical test functions: every optimizer from the same seeded random
//! starts, with success rate, iterations to tolerance, final error and time.
//!
//! Settings (the same for every optimizer on a function, so the table compares directions, not
//! tuning): SGD, RLFGD, CFGD and GLFGD use momentum 0.9 and the function's learning rate from
//! [`sgd_learning_rate`]; the fractional ones use the spec's order 1.5 and other defaults; Adam
//! uses lr 1e-2 and PyTorch's betas. A run succeeds when the loss reaches `tol`; it diverges when
//! the loss exceeds 1e6 times its initial value or stops being finite.

use std::time::Instant;

use fracgrad::testfns::{Problem, TestFn};
use fracgrad::{
    Adam, AdamConfig, AnyOptimizer, FracConfig, FracGd, FracKind, Sgd, SgdConfig, Stop, Termination, minimize,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Settings of the table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OptBenchConfig {
    /// Random starts per function.
    pub starts: usize,
    /// Step budget per run.
    pub max_steps: usize,
    /// Loss at which a run counts as solved.
    pub tol: f64,
    /// Base seed of the starts.
    pub seed: u64,
}

impl Default for OptBenchConfig {
    fn default() -> Self {
        Self { starts: 20, max_steps: 20_000, tol: 1e-8, seed: 0 }
    }
}

/// One row: one optimizer on one function.
#[derive(Debug, Clone, PartialEq)]
pub struct OptBenchRow {
    /// Test function.
    pub function: String,
    /// Optimizer.
    pub optimizer: &'static str,
    /// Learning rate used.
    pub lr: f64,
    /// Runs that reached the tolerance.
    pub solved: usize,
    /// Runs that diverged.
    pub diverged: usize,
    /// Runs in all.
    pub runs: usize,
    /// Median steps to the tolerance over the solved runs.
    pub median_steps: Option<usize>,
    /// Median over all runs of the final distance to the nearest global minimizer.
    pub median_distance: f64,
    /// Mean wall time per run, ms.
    pub ms_per_run: f64,
}

/// The SGD-family learning rate of a function (stable from most starts in its box).
pub fn sgd_learning_rate(f: TestFn) -> f64 {
    match f {
        TestFn::Rosenbrock(_) | TestFn::Beale => 1e-4,
        TestFn::Himmelblau | TestFn::Rastrigin => 1e-3,
        TestFn::Booth | TestFn::Ackley => 1e-2,
    }
}

fn optimizers(f: TestFn) -> Vec<AnyOptimizer> {
    let lr = sgd_learning_rate(f);
    let frac = |kind| {
        AnyOptimizer::Frac(
            FracGd::new(FracConfig { lr, momentum: 0.9, ..FracConfig::of_kind(kind) }).expect("valid"),
        )
    };
    vec![
        AnyOptimizer::Sgd(Sgd::new(SgdConfig { lr, momentum: 0.9, ..SgdConfig::default() }).expect("valid")),
        AnyOptimizer::Adam(Adam::new(AdamConfig { lr: 1e-2, ..AdamConfig::default() }).expect("valid")),
        frac(FracKind::RiemannLiouville),
        frac(FracKind::Caputo),
        frac(FracKind::GrunwaldLetnikov),
    ]
}

/// The seeded random starts of a function (the same for every optimizer).
pub fn starts(f: TestFn, index: usize, cfg: &OptBenchConfig) -> Vec<Vec<f64>> {
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed.wrapping_mul(1_000_003).wrapping_add(index as u64));
    let (lo, hi) = f.domain();
    (0..cfg.starts).map(|_| (0..f.dim()).map(|_| rng.random_range(lo..hi)).collect()).collect()
}

/// Runs the whole table (sequentially: it takes seconds).
pub fn run(cfg: &OptBenchConfig) -> Vec<OptBenchRow> {
    let mut rows = Vec::new();
    for (index, f) in TestFn::ALL.iter().enumerate() {
        let problem = Problem::new(*f);
        let x0s = starts(*f, index, cfg);
        for opt in optimizers(*f) {
            let term = Termination {
                max_steps: cfg.max_steps,
                target_loss: Some(cfg.tol),
                explode_factor: Some(1e6),
            };
            let (mut solved, mut diverged, mut steps, mut dists) = (0, 0, Vec::new(), Vec::new());
            let start = Instant::now();
            for x0 in &x0s {
                let out = minimize(&problem, &opt, x0.clone(), &term);
                match out.stop {
                    Stop::Target => {
                        solved += 1;
                        steps.push(out.steps);
                    }
                    Stop::Diverged(_) => diverged += 1,
                    Stop::Budget => {}
                }
                dists.push(f.distance_to_minimum(&out.params));
            }
            let ms = start.elapsed().as_secs_f64() * 1e3 / x0s.len() as f64;
            steps.sort_unstable();
            dists.sort_by(f64::total_cmp);
            rows.push(OptBenchRow {
                function: f.name(),
                optimizer: opt.name(),
                lr: <AnyOptimizer as fracgrad::Optimizer<f64>>::learning_rate(&opt),
                solved,
                diverged,
                runs: x0s.len(),
                median_steps: (!steps.is_empty()).then(|| steps[steps.len() / 2]),
                median_distance: dists[dists.len() / 2],
                ms_per_run: ms,
            });
        }
    }
    rows
}

/// The rows as a Markdown table.
pub fn to_markdown(rows: &[OptBenchRow]) -> String {
    let mut s = String::from(
        "| function | optimizer | lr | solved | diverged | median steps to tol | median final distance | ms per run |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n",
    );
    for r in rows {
        let steps = r.median_steps.map_or("-".to_string(), |k| k.to_string());
        s += &format!(
            "| {} | {} | {:e} | {}/{} | {} | {} | {:.2e} | {:.2} |\n",
            r.function,
            r.optimizer,
            r.lr,
            r.solved,
            r.runs,
            r.diverged,
            steps,
            r.median_distance,
            r.ms_per_run
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_table_is_deterministic_and_solves_booth() {
        let cfg = OptBenchConfig { starts: 3, max_steps: 3000, ..OptBenchConfig::default() };
        let (a, b) = (run(&cfg), run(&cfg));
        let strip = |rows: &[OptBenchRow]| {
            rows.iter().map(|r| (r.solved, r.median_steps, r.median_distance.to_bits())).collect::<Vec<_>>()
        };
        assert_eq!(strip(&a), strip(&b));
        let booth_sgd = a.iter().find(|r| r.function == "booth" && r.optimizer == "sgd").unwrap();
        assert_eq!(booth_sgd.solved, 3);
        assert!(to_markdown(&a).lines().count() == 2 + TestFn::ALL.len() * 5);
    }
}
