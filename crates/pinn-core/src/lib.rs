//! # pinn-core
//!
//! The physics-informed MLP of time with exact time derivatives. Filled by the PINN issue; this
//! crate is a placeholder in the workspace until then.
