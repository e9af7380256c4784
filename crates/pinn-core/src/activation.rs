//! Activations with the derivatives the three-stream forward and backward passes need.

use crate::Scalar;

/// An activation function `s`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Activation {
    /// `tanh z`.
    Tanh,
    /// `1 / (1 + e^-z)`.
    Sigmoid,
    /// `sin z`.
    Sin,
    /// `ln(1 + e^z)`.
    Softplus,
}

impl Activation {
    /// Every activation.
    pub const ALL: [Activation; 4] =
        [Activation::Tanh, Activation::Sigmoid, Activation::Sin, Activation::Softplus];

    /// A short name: `tanh`, `sigmoid`, `sin`, `softplus`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Tanh => "tanh",
            Self::Sigmoid => "sigmoid",
            Self::Sin => "sin",
            Self::Softplus => "softplus",
        }
    }

    /// Parses [`Activation::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|a| a.name() == name)
    }

    /// `(s, s', s'', s''')` at `z`.
    #[inline(always)]
    pub fn eval<F: Scalar>(self, z: F) -> [F; 4] {
        let one = F::one();
        let two = one + one;
        match self {
            Self::Tanh => {
                // tanh = 1 - 2 / (e^(2z) + 1): one exp, exact limits at +-inf.
                let t = one - two / ((two * z).exp_fast() + one);
                let s1 = one - t * t;
                let s2 = -two * t * s1;
                let s3 = -two * s1 * (s1 - two * t * t);
                [t, s1, s2, s3]
            }
            Self::Sigmoid => {
                let s = one / (one + (-z).exp_fast());
                let s1 = s * (one - s);
                let s2 = s1 * (one - two * s);
                let s3 = s1 * (one - F::of(6.0) * s1);
                [s, s1, s2, s3]
            }
            Self::Sin => {
                let (s, c) = z.sin_cos();
                [s, c, -s, -c]
            }
            Self::Softplus => {
                // ln(1 + e^z) = max(z, 0) + ln(1 + e^-|z|); s' = sigmoid.
                let sp = z.max(F::zero()) + (-z.abs()).exp().ln_1p();
                let s = one / (one + (-z).exp());
                let s1 = s * (one - s);
                [sp, s, s1, s1 * (one - two * s)]
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        for a in Activation::ALL {
            for z in [-3.0f64, -0.7, 0.0, 0.4, 2.5] {
                let h = 1e-5;
                let (m, c, p) = (a.eval(z - h), a.eval(z), a.eval(z + h));
                for k in 0..3 {
                    let fd = (p[k] - m[k]) / (2.0 * h);
                    assert!((fd - c[k + 1]).abs() < 1e-8, "{} d{}: {fd} vs {}", a.name(), k + 1, c[k + 1]);
                }
            }
            assert_eq!(Activation::from_name(a.name()), Some(a));
        }
        assert_eq!(Activation::Tanh.eval(40.0f64)[0], 1.0);
        assert_eq!(Activation::Tanh.eval(-40.0f64)[0], -1.0);
        assert!((Activation::Softplus.eval(50.0f64)[0] - 50.0).abs() < 1e-12);
    }
}
