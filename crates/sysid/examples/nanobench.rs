//! Identifies the Crazyflie 2.1 of the NanoBench flights and evaluates three acceleration models
//! on held-out flights.
//!
//! `cargo run --release -p sysid --example nanobench -- [DATA_DIR]` (default: the repository's
//! data/nanobench): reads every flight of [`sysid::TRAIN_FLIGHTS`] and
//! [`sysid::TEST_FLIGHTS`], fits on the training flights, prints the parameters with their 95 %
//! intervals, the evaluation table on the test flights and the wall time of the fit.

use std::time::Instant;

use sysid::{
    AttitudeMode, ConstantVelocity, FitOptions, Nominal, SignalOptions, Signals, TEST_FLIGHTS, TRAIN_FLIGHTS,
    ThrustTarget, evaluate, identify, table,
};

mod common;

fn load(
    dir: &std::path::Path,
    names: &[&str],
    opts: &SignalOptions,
) -> Result<Vec<Signals>, Box<dyn std::error::Error>> {
    let mut out = vec![];
    for name in names {
        let path = common::log_path(dir, name);
        let file = std::fs::File::open(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let log = flightlog::read(std::io::BufReader::new(file), &flightlog::ReadOptions::default())
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let sig = Signals::from_log(name, &log, opts)?;
        println!(
            "{:<24} rows {:>5}  usable {:>5}  evaluable {:>5}  gaps {:>2}  lag IMU {:>+5.1} ms ({:.2}) motor {:>+5.1} ms ({:.2})  IMU bias ({:+.3}, {:+.3}, {:+.3}) m/s^2",
            name,
            sig.len(),
            sig.usable_rows(),
            sig.evaluable.iter().filter(|&&e| e).count(),
            log.gaps().len(),
            sig.imu_lag_s * 1e3,
            sig.imu_lag_correlation,
            sig.motor_lag_s * 1e3,
            sig.motor_lag_correlation,
            sig.imu_bias_m_s2.x,
            sig.imu_bias_m_s2.y,
            sig.imu_bias_m_s2.z
        );
        out.push(sig);
    }
    Ok(out)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args().nth(1).map_or_else(common::default_dir, std::path::PathBuf::from);
    let sopts = SignalOptions::default();
    println!("train flights:");
    let train = load(&dir, &TRAIN_FLIGHTS, &sopts)?;
    println!("test flights:");
    let test = load(&dir, &TEST_FLIGHTS, &sopts)?;

    let fopts = FitOptions::default();
    let t0 = Instant::now();
    let id = identify(&train, &fopts)?;
    let fit_s = t0.elapsed().as_secs_f64();

    println!(
        "\nthrust target: Vicon acceleration; mass {} kg, arm {} m (given)",
        fopts.mass_kg, fopts.arm_length_m
    );
    println!("thrust form CV RMSE (leave one flight out, N):");
    for (f, e) in &id.form_cv_rmse_n {
        println!("  {f:?}: {e:.5}");
    }
    println!("chosen: {:?}", id.thrust_form);
    println!("motor time constant scan (CV RMSE: thrust N, roll/pitch rad/s^2):");
    for (tau, et, ea) in &id.tau_scan {
        println!("  tau {:>5.1} ms: {et:.5}  {ea:.3}", tau * 1e3);
    }
    println!("chosen tau_motor = {:.1} ms", id.model.motor_tau_s * 1e3);
    println!(
        "\nparameters ({} rows; thrust residual sigma {:.4} N, lag-1 autocorrelation {:.2}):",
        id.rows, id.thrust_sigma_n, id.thrust_rho
    );
    for p in id.thrust_params.iter().chain(&id.drag_params).chain(&id.rotational_params).chain(&id.derived) {
        println!("  {p}");
    }

    // The same fit on the IMU specific force, for comparison.
    let imu = identify(&train, &FitOptions { target: ThrustTarget::Imu, ..fopts.clone() })?;
    println!("\nfor comparison, thrust fitted to the IMU specific force ({:?}):", imu.thrust_form);
    for p in imu.thrust_params.iter().chain(&imu.drag_params) {
        println!("  {p}");
    }

    let horizons = [0.01, 0.1, 0.5];
    let nominal = Nominal::forster_2015();
    for mode in [AttitudeMode::Measured, AttitudeMode::Predicted] {
        let m: Vec<_> = [
            evaluate(&ConstantVelocity, &test, &horizons, mode),
            evaluate(&nominal, &test, &horizons, mode),
            evaluate(&id.model, &test, &horizons, mode),
            evaluate(&imu.model, &test, &horizons, mode),
        ]
        .into_iter()
        .collect();
        let mut m = m;
        m[3].model = "identified (IMU target)".into();
        println!("\ntest flights {TEST_FLIGHTS:?}, k-step attitude {mode:?}:");
        print!("{}", table(&m));
    }
    println!("\nper test flight (identified model, attitude measured):");
    for sig in &test {
        let m = evaluate(&id.model, std::slice::from_ref(sig), &horizons, AttitudeMode::Measured);
        let c = evaluate(&ConstantVelocity, std::slice::from_ref(sig), &horizons, AttitudeMode::Measured);
        println!(
            "  {:<24} rows {:>5}: lin {:.3} (zero {:.3}) m/s^2, ang {:.2} (zero {:.2}) rad/s^2, p@0.5s {:.4} (zero {:.4}) m",
            sig.name,
            m.rows,
            m.lin_rmse_m_s2,
            c.lin_rmse_m_s2,
            m.ang_rmse_rad_s2,
            c.ang_rmse_rad_s2,
            m.k_step[2].2,
            c.k_step[2].2
        );
    }
    println!("\nwall time of the fit (identify, Vicon target): {fit_s:.3} s");
    Ok(())
}
