//! Saving and loading trained weights: a small text format whose header names the format
//! version, the architecture, the activation, the output head and the precision, followed by
//! every parameter as the hexadecimal bits of its value, so a round trip is exact to the bit.
//!
//! ```text
//! quadpinn-weights 1
//! precision f32
//! hidden 128 128 128
//! outputs 10
//! activation tanh
//! fourier 8
//! horizon_s 25.2
//! head_scale 2 2 ...
//! head_offset 0 0 ...
//! hard_ic none | <t_c> <q0 ...>
//! params <count>
//! 3f8ccccd
//! ...
//! ```

use crate::Scalar;
use crate::activation::Activation;
use crate::loss::Head;
use crate::mlp::{Mlp, MlpConfig};

/// The format version written and accepted.
pub const FORMAT_VERSION: u32 = 1;

/// Why a weights file could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WeightsError {
    /// The text is not a weights file of this version, or a line is malformed.
    #[error("line {line}: {message}")]
    Format {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// The file's architecture differs from the one expected.
    #[error("the weights are for a different network: {field} is {found} in the file, {expected} expected")]
    Mismatch {
        /// Which part differs.
        field: &'static str,
        /// In the file.
        found: String,
        /// Expected.
        expected: String,
    },
}

/// The bits of a value, as text, and back.
pub trait Bits: Scalar {
    /// `f32` or `f64`.
    const NAME: &'static str;
    /// Hexadecimal bits.
    fn hex(self) -> String;
    /// From hexadecimal bits.
    fn from_hex(s: &str) -> Option<Self>;
}

impl Bits for f32 {
    const NAME: &'static str = "f32";
    fn hex(self) -> String {
        format!("{:08x}", self.to_bits())
    }
    fn from_hex(s: &str) -> Option<Self> {
        u32::from_str_radix(s, 16).ok().map(f32::from_bits)
    }
}

impl Bits for f64 {
    const NAME: &'static str = "f64";
    fn hex(self) -> String {
        format!("{:016x}", self.to_bits())
    }
    fn from_hex(s: &str) -> Option<Self> {
        u64::from_str_radix(s, 16).ok().map(f64::from_bits)
    }
}

fn join<T: ToString>(v: &[T]) -> String {
    v.iter().map(T::to_string).collect::<Vec<_>>().join(" ")
}

/// The weights file of a network, its head and parameters.
pub fn to_text<F: Bits>(mlp: &Mlp, head: &Head, params: &[F]) -> String {
    let c = mlp.config();
    let mut s = format!("quadpinn-weights {FORMAT_VERSION}\nprecision {}\n", F::NAME);
    s += &format!(
        "hidden {}\noutputs {}\nactivation {}\nfourier {}\nhorizon_s {:?}\n",
        join(&c.hidden),
        c.outputs,
        c.activation.name(),
        c.fourier,
        c.horizon_s
    );
    let dbg = |v: &[f64]| v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(" ");
    s += &format!("head_scale {}\nhead_offset {}\n", dbg(&head.scale), dbg(&head.offset));
    match &head.hard_ic {
        None => s += "hard_ic none\n",
        Some((tc, q0)) => s += &format!("hard_ic {tc:?} {}\n", dbg(q0)),
    }
    s += &format!("params {}\n", params.len());
    for p in params {
        s += &p.hex();
        s.push('\n');
    }
    s
}

/// Reads a weights file. With `expected`, an architecture that differs is an error naming the
/// field.
pub fn from_text<F: Bits>(
    text: &str,
    expected: Option<&MlpConfig>,
) -> Result<(Mlp, Head, Vec<F>), WeightsError> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l.trim()));
    let mut next = |key: &str| -> Result<(usize, Vec<String>), WeightsError> {
        let (line, l) = lines
            .next()
            .ok_or(WeightsError::Format { line: 0, message: format!("the file ends before `{key}`") })?;
        let mut words = l.split_whitespace();
        match words.next() {
            Some(k) if k == key => Ok((line, words.map(str::to_string).collect())),
            other => Err(WeightsError::Format {
                line,
                message: format!("expected `{key}`, found `{}`", other.unwrap_or("")),
            }),
        }
    };
    let bad = |line: usize, what: &str| WeightsError::Format { line, message: format!("cannot read {what}") };
    // Every number of the file is finite: a NaN or an infinity is a corrupt file.
    let num = |line: usize, w: &str, what: &str| {
        w.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad(line, &format!("{what} (finite numbers)")))
    };
    let (line, v) = next("quadpinn-weights")?;
    if v != [FORMAT_VERSION.to_string()] {
        return Err(WeightsError::Format {
            line,
            message: format!("format version {} is not {FORMAT_VERSION}", v.join(" ")),
        });
    }
    let (_, v) = next("precision")?;
    if v != [F::NAME] {
        return Err(WeightsError::Mismatch {
            field: "precision",
            found: v.join(" "),
            expected: F::NAME.into(),
        });
    }
    let (line_h, v) = next("hidden")?;
    let hidden = v
        .iter()
        .map(|w| w.parse::<usize>().map_err(|_| bad(line_h, "the hidden widths")))
        .collect::<Result<Vec<_>, _>>()?;
    let (line_o, v) = next("outputs")?;
    let outputs = v.first().and_then(|w| w.parse().ok()).ok_or(bad(line_o, "the number of outputs"))?;
    let (line_a, v) = next("activation")?;
    let activation = v
        .first()
        .and_then(|w| Activation::from_name(w))
        .ok_or(bad(line_a, "the activation (tanh, sigmoid, sin, softplus)"))?;
    let (line_f, v) = next("fourier")?;
    let fourier = v.first().and_then(|w| w.parse().ok()).ok_or(bad(line_f, "the Fourier features"))?;
    let (line_t, v) = next("horizon_s")?;
    let horizon_s = num(line_t, v.first().map_or("", String::as_str), "the horizon")?;
    let cfg = MlpConfig { hidden, outputs, activation, fourier, horizon_s };
    if let Some(e) = expected {
        let checks: [(&'static str, String, String); 5] = [
            ("hidden", join(&cfg.hidden), join(&e.hidden)),
            ("outputs", cfg.outputs.to_string(), e.outputs.to_string()),
            ("activation", cfg.activation.name().into(), e.activation.name().into()),
            ("fourier", cfg.fourier.to_string(), e.fourier.to_string()),
            ("horizon_s", format!("{:?}", cfg.horizon_s), format!("{:?}", e.horizon_s)),
        ];
        for (field, found, expected) in checks {
            if found != expected {
                return Err(WeightsError::Mismatch { field, found, expected });
            }
        }
    }
    let mlp = Mlp::new(cfg).map_err(|e| WeightsError::Format { line: line_h, message: e.to_string() })?;
    let mut floats = |key: &str, what: &str| -> Result<(usize, Vec<f64>), WeightsError> {
        let (line, v) = next(key)?;
        Ok((line, v.iter().map(|w| num(line, w, what)).collect::<Result<Vec<_>, _>>()?))
    };
    let (ls, scale) = floats("head_scale", "the head scales")?;
    let (lo, offset) = floats("head_offset", "the head offsets")?;
    for (line, v, what) in [(ls, &scale, "head_scale"), (lo, &offset, "head_offset")] {
        if v.len() != outputs {
            return Err(WeightsError::Format {
                line,
                message: format!("{what} has {} values for {outputs} outputs", v.len()),
            });
        }
    }
    let (line, v) = next("hard_ic")?;
    let hard_ic = if v == ["none"] {
        None
    } else {
        let x =
            v.iter().map(|w| num(line, w, "the hard initial conditions")).collect::<Result<Vec<_>, _>>()?;
        let (tc, q0) = x.split_first().ok_or(bad(line, "the hard initial conditions"))?;
        Some((*tc, q0.to_vec()))
    };
    let (line, v) = next("params")?;
    let count: usize = v.first().and_then(|w| w.parse().ok()).ok_or(bad(line, "the parameter count"))?;
    if count != mlp.n_params() {
        return Err(WeightsError::Format {
            line,
            message: format!("{count} parameters for a network of {}", mlp.n_params()),
        });
    }
    // At most one parameter per 8 bytes of the file: a count the file cannot hold allocates
    // nothing beyond its size before it is found short.
    let mut params = Vec::with_capacity(count.min(text.len() / 8));
    for (line, l) in lines.by_ref().take(count) {
        let p = F::from_hex(l).filter(|p| fracgrad::Real::f64(*p).is_finite());
        params.push(p.ok_or(bad(line, "a parameter (hexadecimal bits of a finite number)"))?);
    }
    if params.len() != count {
        return Err(WeightsError::Format {
            line: 0,
            message: format!("the file ends after {} of {count} parameters", params.len()),
        });
    }
    Ok((mlp, Head { scale, offset, hard_ic }, params))
}
