//! The instance state machine and the one table of allowed calls (fmi2-conformance SM-01).
//!
//! Every exported function that takes an instance is checked against [`allowed`] exactly
//! once, before it does any work (`Instance::dispatch`). Per-variable restrictions (notes
//! (a)-(e) of SM-01) are applied by the Get/Set code ([`settable`]); the capability stubs
//! of note (f) are "allowed" here and fail in their own body with the capability's name;
//! the status inquiries of note (g) are allowed here and answer per STAT-01..05.

use super::vars::{Causality, Initial, VarDef, Variability};

/// Instance states. We never enter StepInProgress / StepCanceled (no asynchronous steps).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum State {
    Instantiated,
    InitializationMode,
    StepComplete,
    /// Only after `fmi2DoStep` returned `fmi2Discard` (model requested termination).
    StepFailed,
    Terminated,
    Error,
    Fatal,
}

impl State {
    pub const fn name(self) -> &'static str {
        match self {
            State::Instantiated => "Instantiated",
            State::InitializationMode => "InitializationMode",
            State::StepComplete => "StepComplete",
            State::StepFailed => "StepFailed",
            State::Terminated => "Terminated",
            State::Error => "Error",
            State::Fatal => "Fatal",
        }
    }

    const fn bit(self) -> u8 {
        match self {
            State::Instantiated => I,
            State::InitializationMode => IM,
            State::StepComplete => SC,
            State::StepFailed => SF,
            State::Terminated => T,
            State::Error => E,
            State::Fatal => 0,
        }
    }

    /// Encoding used in serialized FMU states.
    pub const fn to_u8(self) -> u8 {
        match self {
            State::Instantiated => 0,
            State::InitializationMode => 1,
            State::StepComplete => 2,
            State::StepFailed => 3,
            State::Terminated => 4,
            State::Error => 5,
            State::Fatal => 6,
        }
    }

    /// Inverse of [`State::to_u8`]; Fatal is never stored in an FMU state.
    pub const fn from_u8(v: u8) -> Option<State> {
        match v {
            0 => Some(State::Instantiated),
            1 => Some(State::InitializationMode),
            2 => Some(State::StepComplete),
            3 => Some(State::StepFailed),
            4 => Some(State::Terminated),
            5 => Some(State::Error),
            _ => None,
        }
    }

    pub const ALL: [State; 7] = [
        State::Instantiated,
        State::InitializationMode,
        State::StepComplete,
        State::StepFailed,
        State::Terminated,
        State::Error,
        State::Fatal,
    ];
}

impl std::fmt::Display for State {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The FMI functions that take an instance (GetTypesPlatform, GetVersion and Instantiate
/// take none; FreeInstance is always allowed and handled separately).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Func {
    SetDebugLogging,
    FreeInstance,
    SetupExperiment,
    EnterInitializationMode,
    ExitInitializationMode,
    Terminate,
    Reset,
    GetReal,
    GetInteger,
    GetBoolean,
    GetString,
    SetReal,
    SetInteger,
    SetBoolean,
    SetString,
    GetFMUstate,
    SetFMUstate,
    FreeFMUstate,
    SerializedFMUstateSize,
    SerializeFMUstate,
    DeSerializeFMUstate,
    GetDirectionalDerivative,
    SetRealInputDerivatives,
    GetRealOutputDerivatives,
    DoStep,
    CancelStep,
    GetStatus,
    GetRealStatus,
    GetIntegerStatus,
    GetBooleanStatus,
    GetStringStatus,
}

impl Func {
    pub const fn name(self) -> &'static str {
        match self {
            Func::SetDebugLogging => "fmi2SetDebugLogging",
            Func::FreeInstance => "fmi2FreeInstance",
            Func::SetupExperiment => "fmi2SetupExperiment",
            Func::EnterInitializationMode => "fmi2EnterInitializationMode",
            Func::ExitInitializationMode => "fmi2ExitInitializationMode",
            Func::Terminate => "fmi2Terminate",
            Func::Reset => "fmi2Reset",
            Func::GetReal => "fmi2GetReal",
            Func::GetInteger => "fmi2GetInteger",
            Func::GetBoolean => "fmi2GetBoolean",
            Func::GetString => "fmi2GetString",
            Func::SetReal => "fmi2SetReal",
            Func::SetInteger => "fmi2SetInteger",
            Func::SetBoolean => "fmi2SetBoolean",
            Func::SetString => "fmi2SetString",
            Func::GetFMUstate => "fmi2GetFMUstate",
            Func::SetFMUstate => "fmi2SetFMUstate",
            Func::FreeFMUstate => "fmi2FreeFMUstate",
            Func::SerializedFMUstateSize => "fmi2SerializedFMUstateSize",
            Func::SerializeFMUstate => "fmi2SerializeFMUstate",
            Func::DeSerializeFMUstate => "fmi2DeSerializeFMUstate",
            Func::GetDirectionalDerivative => "fmi2GetDirectionalDerivative",
            Func::SetRealInputDerivatives => "fmi2SetRealInputDerivatives",
            Func::GetRealOutputDerivatives => "fmi2GetRealOutputDerivatives",
            Func::DoStep => "fmi2DoStep",
            Func::CancelStep => "fmi2CancelStep",
            Func::GetStatus => "fmi2GetStatus",
            Func::GetRealStatus => "fmi2GetRealStatus",
            Func::GetIntegerStatus => "fmi2GetIntegerStatus",
            Func::GetBooleanStatus => "fmi2GetBooleanStatus",
            Func::GetStringStatus => "fmi2GetStringStatus",
        }
    }

    pub const ALL: [Func; 31] = [
        Func::SetDebugLogging,
        Func::FreeInstance,
        Func::SetupExperiment,
        Func::EnterInitializationMode,
        Func::ExitInitializationMode,
        Func::Terminate,
        Func::Reset,
        Func::GetReal,
        Func::GetInteger,
        Func::GetBoolean,
        Func::GetString,
        Func::SetReal,
        Func::SetInteger,
        Func::SetBoolean,
        Func::SetString,
        Func::GetFMUstate,
        Func::SetFMUstate,
        Func::FreeFMUstate,
        Func::SerializedFMUstateSize,
        Func::SerializeFMUstate,
        Func::DeSerializeFMUstate,
        Func::GetDirectionalDerivative,
        Func::SetRealInputDerivatives,
        Func::GetRealOutputDerivatives,
        Func::DoStep,
        Func::CancelStep,
        Func::GetStatus,
        Func::GetRealStatus,
        Func::GetIntegerStatus,
        Func::GetBooleanStatus,
        Func::GetStringStatus,
    ];
}

impl std::fmt::Display for Func {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

const I: u8 = 1 << 0;
const IM: u8 = 1 << 1;
const SC: u8 = 1 << 2;
const SF: u8 = 1 << 3;
const T: u8 = 1 << 4;
const E: u8 = 1 << 5;
const ANY: u8 = I | IM | SC | SF | T | E;

/// SM-01: the set of states (bit mask) in which `f` may be called. Fatal is never in it
/// (SM-02 is handled before the table; FreeInstance bypasses the table).
pub const fn allowed_mask(f: Func) -> u8 {
    match f {
        Func::SetDebugLogging | Func::FreeInstance | Func::Reset => ANY,
        Func::SetupExperiment | Func::EnterInitializationMode => I,
        Func::ExitInitializationMode => IM,
        Func::Terminate => SC | SF,
        // (a) any variable in InitMode; (b) diagnosis values in StepFailed / Error.
        Func::GetReal | Func::GetInteger | Func::GetBoolean | Func::GetString => {
            IM | SC | SF | T | E
        }
        // (c), (d), (e): per-variable restrictions in `settable`.
        Func::SetReal | Func::SetInteger | Func::SetBoolean | Func::SetString => I | IM | SC,
        Func::GetFMUstate
        | Func::SetFMUstate
        | Func::FreeFMUstate
        | Func::SerializedFMUstateSize
        | Func::SerializeFMUstate
        | Func::DeSerializeFMUstate => ANY,
        // (f): legal sequence, the body then fails naming the disabled capability.
        Func::GetDirectionalDerivative => IM | SC | SF | T | E,
        Func::SetRealInputDerivatives => I | IM | SC,
        Func::GetRealOutputDerivatives => SC | SF | T | E,
        Func::DoStep => SC,
        Func::CancelStep => 0,
        // (g)
        Func::GetStatus
        | Func::GetRealStatus
        | Func::GetIntegerStatus
        | Func::GetBooleanStatus
        | Func::GetStringStatus => SC | SF | T,
    }
}

/// Whether `f` may be called in state `s` (SM-01).
pub const fn allowed(f: Func, s: State) -> bool {
    allowed_mask(f) & s.bit() != 0
}

/// Human-readable list of the states in which `f` is allowed (for log lines).
pub fn allowed_states(f: Func) -> String {
    let names: Vec<&str> = State::ALL
        .iter()
        .filter(|s| allowed(f, **s))
        .map(|s| s.name())
        .collect();
    if f == Func::CancelStep {
        "none: fmi2DoStep is synchronous, so no step is ever in progress".to_owned()
    } else if names.is_empty() {
        "none".to_owned()
    } else {
        names.join(", ")
    }
}

/// SM-01 notes (c), (d), (e) and VAR-04: may variable `v` be set in state `s`?
/// `Err` carries the reason for the log line.
pub fn settable(v: &VarDef, s: State) -> Result<(), String> {
    match v.causality {
        Causality::Independent => {
            return Err("the independent variable is never settable".into());
        }
        Causality::Output => return Err("outputs are never settable".into()),
        Causality::CalculatedParameter => {
            return Err("calculated parameters are never settable".into());
        }
        _ => {}
    }
    if v.variability == Variability::Constant {
        return Err("constants are never settable".into());
    }
    if v.causality == Causality::Input {
        return match s {
            State::Instantiated | State::InitializationMode | State::StepComplete => Ok(()),
            _ => Err(format!("inputs are not settable in state {s}")),
        };
    }
    // Parameters and locals.
    match s {
        State::Instantiated if matches!(v.initial, Initial::Exact | Initial::Approx) => Ok(()),
        State::InitializationMode if v.initial == Initial::Exact => Ok(()),
        State::StepComplete
            if v.causality == Causality::Parameter && v.variability == Variability::Tunable =>
        {
            Ok(())
        }
        State::StepComplete if v.causality == Causality::Parameter => {
            Err("fixed parameters are settable only before fmi2ExitInitializationMode".into())
        }
        _ => Err(format!(
            "a {:?} variable with variability {:?} and initial {:?} is not settable in state {s}",
            v.causality, v.variability, v.initial
        )),
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing)]
mod tests {
    use super::*;
    use crate::fmi2::vars::{Start, VarType};

    /// The SM-01 table written out literally, row by row:
    /// columns Instantiated, InitMode, StepComplete, StepFailed, Terminated, Error.
    const TABLE: &[(Func, [bool; 6])] = &[
        (Func::SetDebugLogging, [true, true, true, true, true, true]),
        (Func::FreeInstance, [true, true, true, true, true, true]),
        (
            Func::SetupExperiment,
            [true, false, false, false, false, false],
        ),
        (
            Func::EnterInitializationMode,
            [true, false, false, false, false, false],
        ),
        (
            Func::ExitInitializationMode,
            [false, true, false, false, false, false],
        ),
        (Func::Terminate, [false, false, true, true, false, false]),
        (Func::Reset, [true, true, true, true, true, true]),
        (Func::GetReal, [false, true, true, true, true, true]),
        (Func::GetInteger, [false, true, true, true, true, true]),
        (Func::GetBoolean, [false, true, true, true, true, true]),
        (Func::GetString, [false, true, true, true, true, true]),
        (Func::SetReal, [true, true, true, false, false, false]),
        (Func::SetInteger, [true, true, true, false, false, false]),
        (Func::SetBoolean, [true, true, true, false, false, false]),
        (Func::SetString, [true, true, true, false, false, false]),
        (Func::GetFMUstate, [true, true, true, true, true, true]),
        (Func::SetFMUstate, [true, true, true, true, true, true]),
        (Func::FreeFMUstate, [true, true, true, true, true, true]),
        (
            Func::SerializedFMUstateSize,
            [true, true, true, true, true, true],
        ),
        (
            Func::SerializeFMUstate,
            [true, true, true, true, true, true],
        ),
        (
            Func::DeSerializeFMUstate,
            [true, true, true, true, true, true],
        ),
        (
            Func::GetDirectionalDerivative,
            [false, true, true, true, true, true],
        ),
        (
            Func::SetRealInputDerivatives,
            [true, true, true, false, false, false],
        ),
        (
            Func::GetRealOutputDerivatives,
            [false, false, true, true, true, true],
        ),
        (Func::DoStep, [false, false, true, false, false, false]),
        (Func::CancelStep, [false, false, false, false, false, false]),
        (Func::GetStatus, [false, false, true, true, true, false]),
        (Func::GetRealStatus, [false, false, true, true, true, false]),
        (
            Func::GetIntegerStatus,
            [false, false, true, true, true, false],
        ),
        (
            Func::GetBooleanStatus,
            [false, false, true, true, true, false],
        ),
        (
            Func::GetStringStatus,
            [false, false, true, true, true, false],
        ),
    ];

    #[test]
    fn table_matches_sm01() {
        assert_eq!(TABLE.len(), Func::ALL.len());
        for (f, row) in TABLE {
            for (k, s) in State::ALL[..6].iter().enumerate() {
                assert_eq!(allowed(*f, *s), row[k], "{f} in {s}");
            }
            assert!(!allowed(*f, State::Fatal), "{f} in Fatal");
        }
    }

    #[test]
    fn state_codes_round_trip() {
        for s in &State::ALL[..6] {
            assert_eq!(State::from_u8(s.to_u8()), Some(*s));
        }
        assert_eq!(State::from_u8(6), None);
        assert_eq!(State::from_u8(255), None);
    }

    fn var(c: Causality, v: Variability, i: Initial) -> VarDef {
        VarDef {
            name: "x",
            value_reference: 1,
            ty: VarType::Real,
            index: 0,
            causality: c,
            variability: v,
            initial: i,
            start: Start::Real(0.0),
            min: None,
            max: None,
            unit: "",
        }
    }

    #[test]
    fn settability_notes_c_d_e() {
        use Causality as C;
        use Initial as In;
        use State as S;
        use Variability as V;
        let input = var(C::Input, V::Continuous, In::None);
        let fixed = var(C::Parameter, V::Fixed, In::Exact);
        let tunable = var(C::Parameter, V::Tunable, In::Exact);
        let output = var(C::Output, V::Continuous, In::Calculated);
        let time = var(C::Independent, V::Continuous, In::None);
        let calc = var(C::CalculatedParameter, V::Fixed, In::Approx);
        let constant = var(C::Local, V::Constant, In::Exact);
        let local_exact = var(C::Local, V::Discrete, In::Exact);
        let local_approx = var(C::Local, V::Discrete, In::Approx);
        for s in [S::Instantiated, S::InitializationMode, S::StepComplete] {
            assert!(settable(&input, s).is_ok());
            assert!(settable(&tunable, s).is_ok());
            assert!(settable(&output, s).is_err());
            assert!(settable(&time, s).is_err());
            assert!(settable(&calc, s).is_err());
            assert!(settable(&constant, s).is_err());
        }
        assert!(settable(&fixed, S::Instantiated).is_ok());
        assert!(settable(&fixed, S::InitializationMode).is_ok());
        assert!(settable(&fixed, S::StepComplete).is_err());
        assert!(settable(&local_exact, S::Instantiated).is_ok());
        assert!(settable(&local_exact, S::InitializationMode).is_ok());
        assert!(settable(&local_exact, S::StepComplete).is_err());
        assert!(settable(&local_approx, S::Instantiated).is_ok());
        assert!(settable(&local_approx, S::InitializationMode).is_err());
    }
}
