//! Wet-clutch friction parameter estimator — estimation-and-control.md §3 (offline batch mode
//! and the building blocks of the online mode).
//!
//! Layers (no dependency on `fmi2` or `plant`: the controller FMU reuses this module):
//! - [`filters`]: derivative estimation, §3.4 (causal SVF for run time; zero-phase
//!   Savitzky–Golay and forward–backward Butterworth offline);
//! - [`torque`]: clutch torque reconstruction `y`, §3.3, with the nominal engine model of
//!   plant-model §3.3 for `T̂_e` (controller-side copy of nominal constants);
//! - [`friction_model`]: the simplified dynamic clutch friction model, §3.5 (apply force,
//!   lumped film, viscous/contact split, regimes);
//! - [`stribeck`]: μ(s) of (2.4), the regressor φ of §3.6 and the separable fit of §3.7 step 3;
//! - [`batch`]: scaled linear least squares with standard errors and the reduced model, §3.6/§3.7;
//! - [`rls`]: recursive least squares with forgetting and covariance safeguards, §3.8;
//! - [`excitation`]: persistence-of-excitation gating, §3.9;
//! - [`accuracy`]: the accuracy measures of §3.10;
//! - [`log`]: a CSV log reader for the interface-named logs (`interface.md`);
//! - [`publish`]: publication of the online estimate to the feedforward, §4.6;
//! - [`offline`]: the offline pipeline (segmenting, viscous pass, Stribeck fit), §3.7.

pub mod accuracy;
pub mod batch;
pub mod excitation;
pub mod filters;
pub mod friction_model;
pub mod log;
pub mod offline;
pub mod online;
pub mod publish;
pub mod rls;
pub mod stribeck;
pub mod torque;

use std::fmt;

/// Errors of the estimator on bad input data or configuration.
#[derive(Debug, Clone, PartialEq)]
pub enum EstimError {
    /// A required log column is absent.
    MissingColumn(String),
    /// A value that is not finite, at a (1-based data) row of a named column.
    NonFinite { column: String, row: usize },
    /// The time column does not increase strictly at `row` (1-based data row).
    NonMonotonicTime { row: usize },
    /// The CSV text itself is malformed (row is the 1-based line number).
    Parse { line: usize, message: String },
    /// Not enough data for the requested operation.
    TooFewSamples {
        needed: usize,
        got: usize,
        what: String,
    },
    /// Data present but not informative enough (slip coverage, excitation, conditioning).
    Excitation(String),
    /// An invalid configuration value.
    Config(String),
    /// A linear algebra failure (singular system).
    Singular(String),
    /// The log file cannot be read.
    Io(String),
}

impl fmt::Display for EstimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EstimError::MissingColumn(c) => write!(f, "missing column `{c}` in the log"),
            EstimError::NonFinite { column, row } => {
                write!(
                    f,
                    "non-finite value (NaN/inf) in column `{column}` at data row {row}"
                )
            }
            EstimError::NonMonotonicTime { row } => {
                write!(
                    f,
                    "column `time` is not strictly increasing at data row {row}"
                )
            }
            EstimError::Parse { line, message } => {
                write!(f, "CSV parse error at line {line}: {message}")
            }
            EstimError::TooFewSamples { needed, got, what } => {
                write!(
                    f,
                    "too few samples for {what}: {got} (need at least {needed})"
                )
            }
            EstimError::Excitation(m) => write!(f, "insufficient excitation: {m}"),
            EstimError::Config(m) => write!(f, "invalid configuration: {m}"),
            EstimError::Singular(m) => write!(f, "singular system: {m}"),
            EstimError::Io(m) => write!(f, "{m}"),
        }
    }
}

impl std::error::Error for EstimError {}

#[cfg(test)]
pub(crate) mod test_util {
    /// Deterministic standard-normal generator (xorshift64* + Box–Muller) for noisy tests.
    pub struct Gauss {
        state: u64,
        spare: Option<f64>,
    }
    impl Gauss {
        pub fn new(seed: u64) -> Self {
            Gauss {
                state: seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1,
                spare: None,
            }
        }
        fn uniform(&mut self) -> f64 {
            self.state ^= self.state >> 12;
            self.state ^= self.state << 25;
            self.state ^= self.state >> 27;
            let v = self.state.wrapping_mul(0x2545_F491_4F6C_DD1D);
            ((v >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        pub fn next(&mut self) -> f64 {
            if let Some(s) = self.spare.take() {
                return s;
            }
            let (u1, u2) = (self.uniform(), self.uniform());
            let r = (-2.0 * u1.ln()).sqrt();
            let a = 2.0 * std::f64::consts::PI * u2;
            self.spare = Some(r * a.sin());
            r * a.cos()
        }
    }
}
