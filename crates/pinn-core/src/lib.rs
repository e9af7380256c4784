//! # pinn-core
//!
//! The physics-informed neural network of *Physics-Aware Machine Learning Approach for
//! High-Precision Quadcopter Dynamics Modeling* (Drones 2025, 9(3), 187), section 3.2: an MLP of
//! time whose exact first and second time derivatives, propagated forward as three streams
//! through every layer, enter the residual of the quadcopter equations; its gradient with respect
//! to every weight is written by hand (reverse mode through the three streams).
//!
//! ```
//! use pinn_core::{Activation, Mlp, MlpConfig};
//!
//! let mlp = Mlp::new(MlpConfig { hidden: vec![16, 16], outputs: 2, activation: Activation::Tanh, fourier: 0, horizon_s: 5.0 })?;
//! let params: Vec<f64> = mlp.init(7);
//! let times: Vec<f64> = (0..8).map(|k| k as f64 * 0.5).collect();
//! let mut ws = mlp.workspace(&times);
//! mlp.forward(&params, &mut ws);
//! // Outputs are 2 x 3N: values, first and second time derivatives.
//! assert_eq!(ws.outputs().len(), 2 * 3 * times.len());
//! // The gradient of the sum of all outputs with respect to every parameter.
//! let dy = vec![1.0; ws.outputs().len()];
//! let mut grad = vec![0.0; mlp.n_params()];
//! mlp.backward(&params, &mut ws, &dy, &mut grad);
//! assert!(grad.iter().all(|g| g.is_finite()));
//! # Ok::<(), pinn_core::PinnError>(())
//! ```
//!
//! The crate takes the vehicle constants as plain numbers: it does not depend on the simulator.

pub mod activation;
pub mod dense;
pub mod dual;
pub mod error;
pub mod fastmath;
mod lbfgs;
pub mod loss;
pub mod mlp;
pub mod refine;
pub mod train;
pub mod weights;

pub use activation::Activation;
pub use dense::{Dense, DenseConfig, DenseWorkspace};
pub use error::PinnError;
pub use loss::{Head, LossKind, LossTerms, QuadLoss, QuadModel, QuadWeights, Residual, Streams};
pub use mlp::{Mlp, MlpConfig, Workspace};
pub use refine::{LbfgsConfig, RefineOutcome, refine};
pub use train::{
    Backoff, BackoffEvent, Pinn, Schedule, Sweep, SweepPoint, TrainConfig, TrainOutcome, TrainStop,
    default_blocks, log_grid, predict, stability_sweep, train,
};

/// The floating-point types the network runs on (`f32`, `f64`): fracgrad's `Real` for the
/// optimizers and faer's field for the products.
pub trait Scalar: fracgrad::Real + faer::traits::ComplexField + fastmath::FastExp {}

impl<T: fracgrad::Real + faer::traits::ComplexField + fastmath::FastExp> Scalar for T {}
