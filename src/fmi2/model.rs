//! The contract between the generic FMI 2.0 co-simulation layer and a model.
//!
//! The FMI layer owns the variable store (every value of every variable of the
//! model's table), the state machine, logging, validation of what a host sets,
//! FMU-state capture and serialization. A model only computes: it reads inputs and
//! parameters from the [`VarStore`], advances its own internal state, and writes
//! outputs back into the store.
//!
//! Variables are addressed by their *type-local index* into the store
//! (`store.real[r::eng_speed]`), the constants `r::*`, `i::*`, `b::*` being generated
//! by `build.rs` from the table in `modelDescription/`.

use super::vars::VarDef;

/// Values of all variables of one instance, indexed by type-local index.
#[derive(Clone, Debug, PartialEq)]
pub struct VarStore {
    pub real: Vec<f64>,
    pub int: Vec<i32>,
    pub boolean: Vec<bool>,
}

/// Static description of a model, registered once (see `crate::fmus`).
pub struct ModelInfo {
    /// `modelIdentifier`, also the shared-library name inside the FMU.
    pub model_identifier: &'static str,
    /// GUID compiled into the binary, compared in `fmi2Instantiate`.
    pub guid: &'static str,
    /// The variable table, in `<ModelVariables>` order.
    pub variables: &'static [VarDef],
    /// The generated modelDescription.xml (the same text `fmu-pack` writes).
    pub model_description_xml: &'static str,
    /// Builds a fresh model (heavy one-time work such as lookup tables goes here).
    pub create: fn(&InstantiateContext) -> Result<Box<dyn Model>, String>,
}

/// What a model may know of its environment at instantiation.
pub struct InstantiateContext<'a> {
    pub instance_name: &'a str,
    /// Decoded `resources/` directory, when the host gave a usable `file:` URI.
    pub resource_dir: Option<&'a std::path::Path>,
}

/// Messages a model wants to pass to the host during a call. The FMI layer turns
/// them into logger calls (in the right category) and into the returned status.
#[derive(Default, Debug)]
pub struct ModelLog {
    /// `logEvents` lines (shown only when debug logging is on).
    pub events: Vec<String>,
    /// Warnings: the call returns `fmi2Warning` if any is present. Rate limiting (LOG-09):
    /// a text identical to one already reported in this run is only counted (the call
    /// then returns `fmi2OK` for it) and summarised at `fmi2Terminate`; put changing
    /// numbers at the end of a message only if each occurrence really matters.
    pub warnings: Vec<String>,
}

impl ModelLog {
    pub fn event(&mut self, msg: impl Into<String>) {
        self.events.push(msg.into());
    }
    pub fn warn(&mut self, msg: impl Into<String>) {
        self.warnings.push(msg.into());
    }
}

/// A failed model computation. Becomes `fmi2Error` plus one log line.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelError(pub String);

impl std::fmt::Display for ModelError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// How a successful step ended.
// (No `Eq`: `t_reached` is an f64.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepEnd {
    /// Reached `t + h`; the simulation may go on.
    Continue,
    /// The model requests the end of the simulation at the reached time
    /// (the layer returns `fmi2Discard` with the terminated flag set).
    Terminate { t_reached: f64 },
}

/// Little-endian writer for model-internal state (part of the FMU state).
#[derive(Default, Debug)]
pub struct StateWriter {
    pub buf: Vec<u8>,
}

impl StateWriter {
    pub fn f64(&mut self, v: f64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn i32(&mut self, v: i32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn bool(&mut self, v: bool) {
        self.buf.push(u8::from(v));
    }
    pub fn f64s(&mut self, v: &[f64]) {
        self.u64(v.len() as u64);
        for x in v {
            self.f64(*x);
        }
    }
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    /// Raw bytes, no length prefix (write the length yourself if the reader needs it).
    pub fn bytes(&mut self, v: &[u8]) {
        self.buf.extend_from_slice(v);
    }
}

/// Bounds-checked little-endian reader; every read fails cleanly on truncation.
pub struct StateReader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> StateReader<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Self { data, pos: 0 }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let end = self
            .pos
            .checked_add(n)
            .filter(|e| *e <= self.data.len())
            .ok_or_else(|| format!("state truncated at byte {} (need {n} more)", self.pos))?;
        let s = self.data.get(self.pos..end).ok_or("state truncated")?;
        self.pos = end;
        Ok(s)
    }
    fn array<const N: usize>(&mut self) -> Result<[u8; N], String> {
        let s = self.take(N)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        Ok(a)
    }
    pub fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_le_bytes(self.array()?))
    }
    pub fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.array()?))
    }
    pub fn i32(&mut self) -> Result<i32, String> {
        Ok(i32::from_le_bytes(self.array()?))
    }
    pub fn bool(&mut self) -> Result<bool, String> {
        match self.take(1)?.first() {
            Some(0) => Ok(false),
            Some(1) => Ok(true),
            other => Err(format!("invalid boolean byte {other:?} in state")),
        }
    }
    /// Reads a length-prefixed f64 vector whose length must equal `expected`.
    pub fn f64s_exact(&mut self, expected: usize) -> Result<Vec<f64>, String> {
        let n = self.u64()?;
        if n != expected as u64 {
            return Err(format!("state vector length {n}, expected {expected}"));
        }
        (0..expected).map(|_| self.f64()).collect()
    }
    /// Reads a length-prefixed f64 vector whose length must be one of `allowed`.
    pub fn f64s_one_of(&mut self, allowed: &[usize]) -> Result<Vec<f64>, String> {
        let n = self.u64()?;
        let len = allowed
            .iter()
            .copied()
            .find(|a| *a as u64 == n)
            .ok_or_else(|| format!("state vector length {n}, expected one of {allowed:?}"))?;
        (0..len).map(|_| self.f64()).collect()
    }
    pub fn remaining(&self) -> usize {
        self.data.len().saturating_sub(self.pos)
    }
    pub fn u8(&mut self) -> Result<u8, String> {
        Ok(u8::from_le_bytes(self.array()?))
    }
    pub fn u32(&mut self) -> Result<u32, String> {
        Ok(u32::from_le_bytes(self.array()?))
    }
    /// Exactly `n` raw bytes (fails cleanly, without allocating, if fewer remain).
    pub fn bytes(&mut self, n: usize) -> Result<&'a [u8], String> {
        self.take(n)
    }
}

/// A model behind one FMU instance. All methods must be deterministic: the same
/// store content and the same internal state give bit-identical results.
pub trait Model: Send {
    /// `fmi2EnterInitializationMode`: the experiment settings of the run (tolerance and
    /// stop time as given to `fmi2SetupExperiment`, `None` when undefined; start time 0 and
    /// no stop time when the master skipped the setup). Optional; the default ignores them.
    /// Called at every `fmi2EnterInitializationMode` (so again after `fmi2Reset`); a model
    /// that uses these values must include them in `save_state`.
    fn setup_experiment(
        &mut self,
        _tolerance: Option<f64>,
        _start_time: f64,
        _stop_time: Option<f64>,
    ) {
    }

    /// `fmi2ExitInitializationMode`: build the initial state from parameters and
    /// inputs at `t0` and write every output (and calculated parameter) into `vars`.
    fn initialize(
        &mut self,
        vars: &mut VarStore,
        t0: f64,
        log: &mut ModelLog,
    ) -> Result<(), ModelError>;

    /// `fmi2DoStep`: advance from `t` to `t + h` with inputs held constant, then
    /// write every output at `t + h` into `vars`.
    fn do_step(
        &mut self,
        vars: &mut VarStore,
        t: f64,
        h: f64,
        log: &mut ModelLog,
    ) -> Result<StepEnd, ModelError>;

    /// `fmi2Reset`: return to the state right after `create` (resource data and
    /// lookup tables may be kept; everything that evolves must be cleared).
    fn reset(&mut self);

    /// Appends the model's internal state (integrator state, discrete modes,
    /// counters, caches that affect results) to `w`.
    fn save_state(&self, w: &mut StateWriter);

    /// Restores what `save_state` wrote; on error the model must be unchanged.
    fn load_state(&mut self, r: &mut StateReader<'_>) -> Result<(), String>;
}
