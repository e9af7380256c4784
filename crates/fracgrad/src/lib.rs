//! # fracgrad
//!
//! Fractional calculus and fractional gradient descent. Filled by the fracgrad issue.
