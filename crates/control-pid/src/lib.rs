//! # control-pid
//!
//! PID, fractional-order PID and the quadcopter control cascade. Filled by the controllers issue;
//! this crate is a placeholder in the workspace until then.
