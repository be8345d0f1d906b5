//! The one error type of the core. Every fallible core function returns it;
//! the bindings turn it into a Python `ValueError` (never a panic across FFI).

use thiserror::Error;

#[derive(Debug, Error, Clone, PartialEq)]
pub enum OgaError {
    /// A machine-description field is missing, non-finite or inconsistent.
    /// `field` is the dotted TOML path, e.g. `axes.Y.friction.i0`.
    #[error("machine field `{field}`: {message}")]
    MachineField { field: String, message: String },

    /// The machine TOML could not be parsed at all.
    #[error("machine TOML: {0}")]
    MachineToml(String),

    /// An input array is malformed. `name` names the argument or column,
    /// `sample` the first offending row when there is one.
    #[error("{}", format_input(name, *sample, message))]
    Input { name: String, sample: Option<usize>, message: String },

    /// A string option names none of its choices (`expected` lists them as
    /// the message shows them).
    #[error("`{name}` must be {expected}, got {got:?}")]
    UnknownOption { name: &'static str, expected: &'static str, got: String },

    /// The computation was cancelled (Ctrl-C) through `progress::request_cancel`.
    #[error("cancelled")]
    Cancelled,

    /// The plan cannot follow the program at a block (a flip, a deviation
    /// beyond the tolerance): `sample` is the toolpath row, the message says
    /// what is needed and the ways out.
    #[error("plan refused at sample {sample}: {message}")]
    Plan { sample: usize, message: String },

    /// A pose cannot be reached inside the axis ranges.
    #[error("sample {sample}: {message}")]
    Unreachable { sample: usize, message: String },
}

fn format_input(name: &str, sample: Option<usize>, message: &str) -> String {
    match sample {
        Some(k) => format!("`{name}` at sample {k}: {message}"),
        None => format!("`{name}`: {message}"),
    }
}

impl OgaError {
    pub fn field(field: impl Into<String>, message: impl Into<String>) -> Self {
        OgaError::MachineField { field: field.into(), message: message.into() }
    }
    pub fn input(name: impl Into<String>, message: impl Into<String>) -> Self {
        OgaError::Input { name: name.into(), sample: None, message: message.into() }
    }
    pub fn input_at(name: impl Into<String>, sample: usize, message: impl Into<String>) -> Self {
        OgaError::Input { name: name.into(), sample: Some(sample), message: message.into() }
    }
}

pub type Result<T> = std::result::Result<T, OgaError>;
