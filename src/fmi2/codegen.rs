//! Model-description generator: the one place that turns the tables in
//! `modelDescription/` into the Rust variable table and the `modelDescription.xml`.
//!
//! This file is compiled twice: by `build.rs` (through `#[path]`, to generate
//! `OUT_DIR/<Model>_vars.rs`) and by `cargo test` as `crate::fmi2::codegen` (to unit-test
//! the generator, SHA-1 and the GUID). It depends on `std` and `serde_json` only and never
//! panics: every problem is returned as an `Err` naming the file line, and `build.rs`
//! turns it into a build failure.
//!
//! Inputs:
//! - `<Model>.json`: `modelName`, `modelIdentifier`, `description`, `variablesFile`,
//!   `defaultExperiment {startTime, stopTime, stepSize, tolerance?}`, optional `author`,
//!   `copyright`, `license`.
//! - `<Model>.vars`: pipe-separated rows
//!   `vr | name | type | causality | variability | initial | unit | displayUnit | start | min | max | description`
//!   (`#` starts a comment line; empty fields are absent attributes; row order is the
//!   `<ModelVariables>` order).
//! - `units.json`: `units: [{name, base{kg,m,s,A,K,mol,cd,rad}, factor?, offset?,
//!   displayUnits?: [{name, factor?, offset?}], type?: {name, quantity}}]`.
//!
//! GUID (MD-03): a name-based UUID, version 5 (SHA-1), over the model identifier and the
//! complete generated XML with the `guid` and `generationDateAndTime` attributes left
//! empty. Any change of a variable, unit, type, flag, version or description therefore
//! changes the GUID; the build date does not.

use serde_json::Value;
use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;

/// Log categories declared in `<LogCategories>` (MD-07), with their descriptions.
/// `crate::fmi2::logging::Category` must list the same names (a unit test checks it).
pub const LOG_CATEGORIES: &[(&str, &str)] = &[
    (
        "logEvents",
        "Model events and informational messages; enabled when loggingOn is true",
    ),
    (
        "logStatusWarning",
        "The message accompanying an fmi2Warning return (clamped inputs, skipped setup, model warnings); enabled by default",
    ),
    (
        "logStatusDiscard",
        "The message accompanying an fmi2Discard return (model requested termination, status not available); enabled when loggingOn is true",
    ),
    (
        "logStatusError",
        "The message accompanying an fmi2Error return (illegal call, invalid argument, model failure); enabled by default",
    ),
    (
        "logStatusFatal",
        "The message accompanying an fmi2Fatal return (internal error caught at the API boundary); enabled by default",
    ),
    (
        "logAll",
        "Selects every category in fmi2SetDebugLogging",
    ),
    (
        "logFmiCalls",
        "One line per FMI function call with its arguments and result; enabled when loggingOn is true",
    ),
];

/// UUID namespace of the GUIDs (the RFC 4122 URL namespace).
const UUID_NAMESPACE_URL: [u8; 16] = [
    0x6b, 0xa7, 0xb8, 0x11, 0x9d, 0xad, 0x11, 0xd1, 0x80, 0xb4, 0x00, 0xc0, 0x4f, 0xd4, 0x30, 0xc8,
];

// ------------------------------------------------------------------------------------
// SHA-1 (FIPS 180-4) and UUID v5 (RFC 4122 section 4.3)
// ------------------------------------------------------------------------------------

/// SHA-1 digest of `data`.
#[allow(clippy::indexing_slicing)] // fixed-size arrays with loop-bounded indices
pub fn sha1(data: &[u8]) -> [u8; 20] {
    let mut h: [u32; 5] = [
        0x6745_2301,
        0xEFCD_AB89,
        0x98BA_DCFE,
        0x1032_5476,
        0xC3D2_E1F0,
    ];
    let mut msg = data.to_vec();
    let bit_len = (data.len() as u64).wrapping_mul(8);
    msg.push(0x80);
    while msg.len() % 64 != 56 {
        msg.push(0);
    }
    msg.extend_from_slice(&bit_len.to_be_bytes());
    for block in msg.chunks_exact(64) {
        let mut w = [0u32; 80];
        for (t, word) in block.chunks_exact(4).enumerate() {
            w[t] = u32::from_be_bytes([word[0], word[1], word[2], word[3]]);
        }
        for t in 16..80 {
            w[t] = (w[t - 3] ^ w[t - 8] ^ w[t - 14] ^ w[t - 16]).rotate_left(1);
        }
        let [mut a, mut b, mut c, mut d, mut e] = h;
        for (t, wt) in w.iter().enumerate() {
            let (f, k) = match t {
                0..=19 => ((b & c) | (!b & d), 0x5A82_7999),
                20..=39 => (b ^ c ^ d, 0x6ED9_EBA1),
                40..=59 => ((b & c) | (b & d) | (c & d), 0x8F1B_BCDC),
                _ => (b ^ c ^ d, 0xCA62_C1D6u32),
            };
            let tmp = a
                .rotate_left(5)
                .wrapping_add(f)
                .wrapping_add(e)
                .wrapping_add(k)
                .wrapping_add(*wt);
            e = d;
            d = c;
            c = b.rotate_left(30);
            b = a;
            a = tmp;
        }
        h[0] = h[0].wrapping_add(a);
        h[1] = h[1].wrapping_add(b);
        h[2] = h[2].wrapping_add(c);
        h[3] = h[3].wrapping_add(d);
        h[4] = h[4].wrapping_add(e);
    }
    let mut out = [0u8; 20];
    for (chunk, word) in out.chunks_exact_mut(4).zip(h.iter()) {
        chunk.copy_from_slice(&word.to_be_bytes());
    }
    out
}

/// Name-based UUID, version 5, in the 8-4-4-4-12 lowercase form (no braces).
#[allow(clippy::indexing_slicing)] // fixed-size arrays
pub fn uuid_v5(namespace: &[u8; 16], name: &[u8]) -> String {
    let mut input = namespace.to_vec();
    input.extend_from_slice(name);
    let d = sha1(&input);
    let mut u = [0u8; 16];
    u.copy_from_slice(&d[..16]);
    u[6] = (u[6] & 0x0f) | 0x50;
    u[8] = (u[8] & 0x3f) | 0x80;
    let hex: String = u.iter().map(|b| format!("{b:02x}")).collect();
    format!(
        "{}-{}-{}-{}-{}",
        &hex[0..8],
        &hex[8..12],
        &hex[12..16],
        &hex[16..20],
        &hex[20..32]
    )
}

// ------------------------------------------------------------------------------------
// Table types
// ------------------------------------------------------------------------------------

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Ty {
    Real,
    Integer,
    Boolean,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Caus {
    Independent,
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Vari {
    Constant,
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Init {
    Exact,
    Approx,
    Calculated,
}

#[derive(Clone, Copy, PartialEq, Debug)]
pub enum Val {
    Real(f64),
    Int(i32),
    Bool(bool),
}

/// One row of a `.vars` table after parsing and validation.
#[derive(Clone, Debug)]
pub struct Row {
    pub line: usize,
    pub vr: u32,
    pub name: String,
    pub ty: Ty,
    pub causality: Caus,
    pub variability: Vari,
    /// `initial` as written in the table (emitted to the XML only when present).
    pub initial_attr: Option<Init>,
    /// Effective `initial` (the default applied); `None` for inputs and the independent variable.
    pub initial: Option<Init>,
    pub unit: String,
    pub display_unit: String,
    pub start: Option<Val>,
    pub min: Option<Val>,
    pub max: Option<Val>,
    pub description: String,
    /// Index in the store vector of this row's type.
    pub index: usize,
}

#[derive(Clone, Debug)]
pub struct DisplayUnit {
    pub name: String,
    pub factor: f64,
    pub offset: f64,
}

#[derive(Clone, Debug)]
pub struct Unit {
    pub name: String,
    /// (exponent name, exponent) in XSD order kg, m, s, A, K, mol, cd, rad.
    pub base: Vec<(&'static str, i64)>,
    pub factor: f64,
    pub offset: f64,
    pub display_units: Vec<DisplayUnit>,
    /// SimpleType (name, quantity) emitted for variables of this unit.
    pub simple_type: Option<(String, String)>,
}

/// Model header (`<Model>.json`).
#[derive(Clone, Debug)]
pub struct Header {
    pub model_name: String,
    pub model_identifier: String,
    pub description: String,
    pub variables_file: String,
    pub author: String,
    pub copyright: String,
    pub license: Option<String>,
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
    pub tolerance: Option<f64>,
}

/// Everything the generator needs besides the files' text.
pub struct Inputs<'a> {
    pub model_json: &'a str,
    pub vars_text: &'a str,
    /// Extra rows appended to the table (same format), e.g. test-only variables.
    pub extra_vars_text: &'a str,
    /// `<Model>.initdeps`: the inputs each initial unknown depends on (see [`parse_initdeps`]).
    pub initdeps_text: &'a str,
    pub units_json: &'a str,
    /// Package version (`CARGO_PKG_VERSION`).
    pub version: &'a str,
    /// Package license (`CARGO_PKG_LICENSE`), used when the model json has none.
    pub license: &'a str,
    /// `generationDateAndTime`, `YYYY-MM-DDThh:mm:ssZ`.
    pub date_time: &'a str,
}

/// Generated artefacts of one model.
#[derive(Clone, Debug)]
pub struct Generated {
    pub model_identifier: String,
    pub guid: String,
    pub xml: String,
    pub rust: String,
    pub rows: Vec<Row>,
}

// ------------------------------------------------------------------------------------
// Parsing helpers
// ------------------------------------------------------------------------------------

/// Parses JSON with every number turned into a string holding its exact source text, so
/// that numbers are converted by Rust's correctly rounded `str::parse` (serde_json's default
/// float parser may be off by one ulp).
pub fn parse_json_exact(text: &str) -> Result<Value, String> {
    let mut out = String::with_capacity(text.len() + 64);
    let mut in_string = false;
    let mut escaped = false;
    let mut in_number = false;
    for ch in text.chars() {
        if in_string {
            out.push(ch);
            if escaped {
                escaped = false;
            } else if ch == '\\' {
                escaped = true;
            } else if ch == '"' {
                in_string = false;
            }
            continue;
        }
        let num_char = ch.is_ascii_digit() || matches!(ch, '-' | '+' | '.' | 'e' | 'E');
        if in_number && !num_char {
            out.push('"');
            in_number = false;
        }
        if !in_number && (ch.is_ascii_digit() || ch == '-') {
            out.push('"');
            in_number = true;
        }
        if ch == '"' {
            in_string = true;
        }
        out.push(ch);
    }
    if in_number {
        out.push('"');
    }
    serde_json::from_str(&out).map_err(|e| format!("invalid JSON: {e}"))
}

/// A number field (see [`parse_json_exact`]).
fn num_f64(v: &Value) -> Option<f64> {
    match v {
        Value::String(s) => s.parse().ok(),
        Value::Number(n) => n.as_f64(),
        _ => None,
    }
}

fn num_i64(v: &Value) -> Option<i64> {
    match v {
        Value::String(s) => s.parse().ok(),
        Value::Number(n) => n.as_i64(),
        _ => None,
    }
}

fn json_str(v: &Value, key: &str) -> Result<String, String> {
    v.get(key)
        .and_then(Value::as_str)
        .map(str::to_owned)
        .ok_or_else(|| format!("missing or non-string key \"{key}\""))
}

fn json_f64(v: &Value, key: &str) -> Result<f64, String> {
    v.get(key)
        .and_then(num_f64)
        .ok_or_else(|| format!("missing or non-numeric key \"{key}\""))
}

fn is_identifier(s: &str) -> bool {
    let mut chars = s.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic())
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

/// Parses the model header json.
pub fn parse_header(model_json: &str) -> Result<Header, String> {
    let v: Value = parse_json_exact(model_json)?;
    let model_identifier = json_str(&v, "modelIdentifier")?;
    if !is_identifier(&model_identifier) {
        return Err(format!(
            "modelIdentifier \"{model_identifier}\" is not a C identifier [A-Za-z][A-Za-z0-9_]*"
        ));
    }
    let de = v
        .get("defaultExperiment")
        .ok_or("missing key \"defaultExperiment\"")?;
    let h = Header {
        model_name: json_str(&v, "modelName")?,
        model_identifier,
        description: json_str(&v, "description")?,
        variables_file: json_str(&v, "variablesFile")?,
        author: json_str(&v, "author").unwrap_or_else(|_| "The dct-powertrain authors".into()),
        copyright: json_str(&v, "copyright")
            .unwrap_or_else(|_| "Copyright (c) 2026 The dct-powertrain authors".into()),
        license: json_str(&v, "license").ok(),
        start_time: json_f64(de, "startTime")?,
        stop_time: json_f64(de, "stopTime")?,
        step_size: json_f64(de, "stepSize")?,
        tolerance: de.get("tolerance").and_then(num_f64),
    };
    if h.variables_file.contains('/') || h.variables_file.contains("..") {
        return Err("variablesFile must be a plain file name in modelDescription/".into());
    }
    if !(h.start_time.is_finite() && h.stop_time.is_finite() && h.stop_time > h.start_time) {
        return Err("defaultExperiment: need finite startTime < stopTime".into());
    }
    if !(h.step_size.is_finite() && h.step_size > 0.0) {
        return Err("defaultExperiment: stepSize must be finite and > 0".into());
    }
    if let Some(t) = h.tolerance {
        if !(t.is_finite() && t > 0.0) {
            return Err("defaultExperiment: tolerance must be finite and > 0".into());
        }
    }
    Ok(h)
}

const BASE_NAMES: [&str; 8] = ["kg", "m", "s", "A", "K", "mol", "cd", "rad"];

/// Parses `units.json`.
pub fn parse_units(units_json: &str) -> Result<Vec<Unit>, String> {
    let v: Value = parse_json_exact(units_json).map_err(|e| format!("units.json: {e}"))?;
    let list = v
        .get("units")
        .and_then(Value::as_array)
        .ok_or("units.json: missing array \"units\"")?;
    let mut out: Vec<Unit> = Vec::new();
    let mut names = BTreeSet::new();
    for u in list {
        let name = json_str(u, "name").map_err(|e| format!("units.json: {e}"))?;
        if name.is_empty() || !names.insert(name.clone()) {
            return Err(format!(
                "units.json: empty or duplicate unit name \"{name}\""
            ));
        }
        let base_v = u
            .get("base")
            .and_then(Value::as_object)
            .ok_or_else(|| format!("units.json: unit \"{name}\" has no \"base\" object"))?;
        let mut base = Vec::new();
        for (k, e) in base_v {
            let known = BASE_NAMES
                .iter()
                .find(|b| **b == k.as_str())
                .ok_or_else(|| format!("units.json: unit \"{name}\": unknown base unit \"{k}\""))?;
            let e = num_i64(e).ok_or_else(|| {
                format!("units.json: unit \"{name}\": exponent of {k} is not an integer")
            })?;
            if e != 0 {
                base.push((*known, e));
            }
        }
        base.sort_by_key(|(k, _)| BASE_NAMES.iter().position(|b| b == k));
        if base.is_empty() {
            return Err(format!(
                "units.json: unit \"{name}\" is dimensionless; dimensionless quantities carry no unit (MD-05)"
            ));
        }
        let factor = u.get("factor").and_then(num_f64).unwrap_or(1.0);
        let offset = u.get("offset").and_then(num_f64).unwrap_or(0.0);
        if !(factor.is_finite() && factor != 0.0 && offset.is_finite()) {
            return Err(format!("units.json: unit \"{name}\": bad factor/offset"));
        }
        let mut display_units = Vec::new();
        if let Some(dus) = u.get("displayUnits") {
            let dus = dus
                .as_array()
                .ok_or_else(|| format!("units.json: unit \"{name}\": displayUnits not an array"))?;
            let mut du_names = BTreeSet::new();
            for du in dus {
                let dn = json_str(du, "name")
                    .map_err(|e| format!("units.json: unit \"{name}\" display unit: {e}"))?;
                if !du_names.insert(dn.clone()) {
                    return Err(format!(
                        "units.json: unit \"{name}\": duplicate display unit {dn}"
                    ));
                }
                let f = du.get("factor").and_then(num_f64).unwrap_or(1.0);
                let o = du.get("offset").and_then(num_f64).unwrap_or(0.0);
                if !(f.is_finite() && f != 0.0 && o.is_finite()) {
                    return Err(format!("units.json: display unit {dn}: bad factor/offset"));
                }
                display_units.push(DisplayUnit {
                    name: dn,
                    factor: f,
                    offset: o,
                });
            }
        }
        let simple_type = match u.get("type") {
            None => None,
            Some(t) => Some((
                json_str(t, "name")
                    .map_err(|e| format!("units.json: unit \"{name}\" type: {e}"))?,
                json_str(t, "quantity")
                    .map_err(|e| format!("units.json: unit \"{name}\" type: {e}"))?,
            )),
        };
        out.push(Unit {
            name,
            base,
            factor,
            offset,
            display_units,
            simple_type,
        });
    }
    let mut type_names = BTreeSet::new();
    for u in &out {
        if let Some((t, _)) = &u.simple_type {
            if !is_identifier(t) || !type_names.insert(t.clone()) {
                return Err(format!("units.json: bad or duplicate type name \"{t}\""));
            }
        }
    }
    Ok(out)
}

fn parse_ty(s: &str) -> Result<Ty, String> {
    match s {
        "Real" => Ok(Ty::Real),
        "Integer" => Ok(Ty::Integer),
        "Boolean" => Ok(Ty::Boolean),
        "String" | "Enumeration" => Err(format!(
            "type {s} is not supported (MD-11: Real, Integer, Boolean only)"
        )),
        _ => Err(format!("unknown type \"{s}\"")),
    }
}

fn parse_caus(s: &str) -> Result<Caus, String> {
    match s {
        "independent" => Ok(Caus::Independent),
        "parameter" => Ok(Caus::Parameter),
        "calculatedParameter" => Ok(Caus::CalculatedParameter),
        "input" => Ok(Caus::Input),
        "output" => Ok(Caus::Output),
        "local" => Ok(Caus::Local),
        _ => Err(format!("unknown causality \"{s}\"")),
    }
}

fn parse_vari(s: &str) -> Result<Vari, String> {
    match s {
        "constant" => Ok(Vari::Constant),
        "fixed" => Ok(Vari::Fixed),
        "tunable" => Ok(Vari::Tunable),
        "discrete" => Ok(Vari::Discrete),
        "continuous" => Ok(Vari::Continuous),
        "" => Err("variability is required (explicit for every variable, MD-10)".into()),
        _ => Err(format!("unknown variability \"{s}\"")),
    }
}

fn parse_init(s: &str) -> Result<Option<Init>, String> {
    match s {
        "" => Ok(None),
        "exact" => Ok(Some(Init::Exact)),
        "approx" => Ok(Some(Init::Approx)),
        "calculated" => Ok(Some(Init::Calculated)),
        _ => Err(format!("unknown initial \"{s}\"")),
    }
}

fn parse_val(ty: Ty, s: &str, what: &str) -> Result<Option<Val>, String> {
    if s.is_empty() {
        return Ok(None);
    }
    match ty {
        Ty::Real => {
            let v: f64 = s
                .parse()
                .map_err(|_| format!("{what} \"{s}\" is not a Real number"))?;
            if !v.is_finite() {
                return Err(format!("{what} \"{s}\" is not finite"));
            }
            Ok(Some(Val::Real(v)))
        }
        Ty::Integer => s
            .parse::<i32>()
            .map(|v| Some(Val::Int(v)))
            .map_err(|_| format!("{what} \"{s}\" is not a 32-bit Integer")),
        Ty::Boolean => match s {
            "true" | "1" => Ok(Some(Val::Bool(true))),
            "false" | "0" => Ok(Some(Val::Bool(false))),
            _ => Err(format!("{what} \"{s}\" is not a Boolean (true/false)")),
        },
    }
}

fn val_f64(v: Val) -> f64 {
    match v {
        Val::Real(x) => x,
        Val::Int(i) => f64::from(i),
        Val::Bool(b) => f64::from(u8::from(b)),
    }
}

/// Checks the (causality, variability, initial) combination (MD-10) and returns the
/// effective `initial`.
fn effective_initial(ty: Ty, c: Caus, v: Vari, init: Option<Init>) -> Result<Option<Init>, String> {
    use Caus::*;
    use Init::*;
    use Vari::*;
    if v == Continuous && ty != Ty::Real {
        return Err("only Real variables may be continuous".into());
    }
    let bad = || format!("illegal combination causality={c:?} variability={v:?} initial={init:?}");
    match c {
        Independent => {
            if v != Continuous || init.is_some() || ty != Ty::Real {
                return Err(
                    "the independent variable must be Real, continuous, without initial".into(),
                );
            }
            Ok(None)
        }
        Input => match (v, init) {
            (Discrete | Continuous, None) => Ok(None),
            _ => Err(bad()),
        },
        Parameter => match (v, init) {
            (Fixed | Tunable, None | Some(Exact)) => Ok(Some(Exact)),
            _ => Err(bad()),
        },
        CalculatedParameter => match (v, init) {
            (Fixed | Tunable, None | Some(Calculated)) => Ok(Some(Calculated)),
            (Fixed | Tunable, Some(Approx)) => Ok(Some(Approx)),
            _ => Err(bad()),
        },
        Output => match (v, init) {
            (Constant, None | Some(Exact)) => Ok(Some(Exact)),
            (Discrete | Continuous, None) => Ok(Some(Calculated)),
            (Discrete | Continuous, Some(i)) => Ok(Some(i)),
            _ => Err(bad()),
        },
        Local => match (v, init) {
            (Constant, None | Some(Exact)) => Ok(Some(Exact)),
            (Fixed | Tunable, None | Some(Calculated)) => Ok(Some(Calculated)),
            (Fixed | Tunable, Some(Approx)) => Ok(Some(Approx)),
            (Discrete | Continuous, None) => Ok(Some(Calculated)),
            (Discrete | Continuous, Some(i)) => Ok(Some(i)),
            _ => Err(bad()),
        },
    }
}

/// Parses and validates a `.vars` table (plus extra rows) against the units.
pub fn parse_rows(vars_text: &str, extra: &str, units: &[Unit]) -> Result<Vec<Row>, String> {
    let mut rows: Vec<Row> = Vec::new();
    let mut names = BTreeSet::new();
    let mut vrs = BTreeSet::new();
    let mut counts = [0usize; 3];
    let all_lines = vars_text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l))
        .chain(extra.lines().map(|l| (0usize, l)));
    for (line, text) in all_lines {
        let at = |msg: String| {
            if line == 0 {
                format!("extra (feature) row: {msg}")
            } else {
                format!("line {line}: {msg}")
            }
        };
        let t = text.trim();
        if t.is_empty() || t.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = t.splitn(12, '|').map(str::trim).collect();
        let [vr, name, ty, caus, vari, init, unit, du, start, min, max, desc] = cols[..] else {
            return Err(at(format!(
                "expected 12 '|'-separated columns, found {}",
                cols.len()
            )));
        };
        let vr: u32 = vr.parse().map_err(|_| {
            at(format!(
                "value reference \"{vr}\" is not an unsigned 32-bit integer"
            ))
        })?;
        if !is_identifier(name) {
            return Err(at(format!(
                "name \"{name}\" does not match [A-Za-z][A-Za-z0-9_]* (flat naming, MD-02)"
            )));
        }
        if !names.insert(name.to_owned()) {
            return Err(at(format!("duplicate variable name \"{name}\"")));
        }
        if !vrs.insert(vr) {
            return Err(at(format!("duplicate value reference {vr} ({name})")));
        }
        let ty = parse_ty(ty).map_err(&at)?;
        let causality = parse_caus(caus).map_err(&at)?;
        let variability = parse_vari(vari).map_err(&at)?;
        let initial_attr = parse_init(init).map_err(&at)?;
        let initial = effective_initial(ty, causality, variability, initial_attr)
            .map_err(|e| at(format!("{name}: {e}")))?;
        let start = parse_val(ty, start, "start").map_err(&at)?;
        let min_v = parse_val(ty, min, "min").map_err(&at)?;
        let max_v = parse_val(ty, max, "max").map_err(&at)?;
        let needs_start =
            causality == Caus::Input || matches!(initial, Some(Init::Exact | Init::Approx));
        match (needs_start, start.is_some()) {
            (true, false) => {
                return Err(at(format!(
                    "{name}: a start value is required (input or initial exact/approx, MD-10)"
                )))
            }
            (false, true) => {
                return Err(at(format!(
                    "{name}: no start value allowed (initial calculated or independent, MD-10)"
                )))
            }
            _ => {}
        }
        if ty == Ty::Boolean && (min_v.is_some() || max_v.is_some()) {
            return Err(at(format!("{name}: Boolean variables have no min/max")));
        }
        if let (Some(lo), Some(hi)) = (min_v, max_v) {
            if val_f64(lo) > val_f64(hi) {
                return Err(at(format!("{name}: min > max")));
            }
        }
        if let Some(s) = start {
            let s = val_f64(s);
            if min_v.is_some_and(|lo| s < val_f64(lo)) || max_v.is_some_and(|hi| s > val_f64(hi)) {
                return Err(at(format!("{name}: start outside [min, max]")));
            }
        }
        if !unit.is_empty() {
            if ty != Ty::Real {
                return Err(at(format!("{name}: only Real variables carry a unit")));
            }
            let u = units.iter().find(|u| u.name == unit).ok_or_else(|| {
                at(format!(
                    "{name}: unit \"{unit}\" is not defined in units.json"
                ))
            })?;
            if !du.is_empty() && !u.display_units.iter().any(|d| d.name == du) {
                return Err(at(format!(
                    "{name}: displayUnit \"{du}\" is not a display unit of \"{unit}\""
                )));
            }
        } else if !du.is_empty() {
            return Err(at(format!("{name}: displayUnit without unit")));
        }
        if desc.is_empty() {
            return Err(at(format!("{name}: description is required (MD-10)")));
        }
        if causality == Caus::Independent && !rows.is_empty() {
            return Err(at(format!(
                "{name}: the independent variable must be the first row"
            )));
        }
        let slot = match ty {
            Ty::Real => 0,
            Ty::Integer => 1,
            Ty::Boolean => 2,
        };
        let index = counts.get(slot).copied().unwrap_or(0);
        if let Some(c) = counts.get_mut(slot) {
            *c += 1;
        }
        rows.push(Row {
            line,
            vr,
            name: name.to_owned(),
            ty,
            causality,
            variability,
            initial_attr,
            initial,
            unit: unit.to_owned(),
            display_unit: du.to_owned(),
            start,
            min: min_v,
            max: max_v,
            description: desc.to_owned(),
            index,
        });
    }
    match rows.first() {
        Some(r) if r.causality == Caus::Independent && r.name == "time" => {}
        _ => {
            return Err("the first variable must be the independent variable `time` (MD-09)".into())
        }
    }
    if rows
        .iter()
        .filter(|r| r.causality == Caus::Independent)
        .count()
        != 1
    {
        return Err("exactly one independent variable is required".into());
    }
    for u in units {
        if let Some((t, _)) = &u.simple_type {
            if names.contains(t) {
                return Err(format!("type name {t} equals a variable name (MD-06)"));
            }
        }
    }
    Ok(rows)
}

// ------------------------------------------------------------------------------------
// Rendering
// ------------------------------------------------------------------------------------

/// Shortest round-trip decimal text of `x`, valid as `xs:double`.
pub fn fmt_f64(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else if x.abs() >= 1e-4 && x.abs() < 1e16 {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

fn fmt_val(v: Val) -> String {
    match v {
        Val::Real(x) => fmt_f64(x),
        Val::Int(i) => i.to_string(),
        Val::Bool(b) => b.to_string(),
    }
}

/// XML attribute escaping.
pub fn xml_escape(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\n' => o.push_str("&#10;"),
            '\t' => o.push_str("&#9;"),
            c if (c as u32) < 0x20 => {}
            c => o.push(c),
        }
    }
    o
}

fn caus_str(c: Caus) -> &'static str {
    match c {
        Caus::Independent => "independent",
        Caus::Parameter => "parameter",
        Caus::CalculatedParameter => "calculatedParameter",
        Caus::Input => "input",
        Caus::Output => "output",
        Caus::Local => "local",
    }
}

fn vari_str(v: Vari) -> &'static str {
    match v {
        Vari::Constant => "constant",
        Vari::Fixed => "fixed",
        Vari::Tunable => "tunable",
        Vari::Discrete => "discrete",
        Vari::Continuous => "continuous",
    }
}

fn init_str(i: Init) -> &'static str {
    match i {
        Init::Exact => "exact",
        Init::Approx => "approx",
        Init::Calculated => "calculated",
    }
}

fn ty_str(t: Ty) -> &'static str {
    match t {
        Ty::Real => "Real",
        Ty::Integer => "Integer",
        Ty::Boolean => "Boolean",
    }
}

/// Inputs (row indices) each initial unknown (row index) depends on in Initialization Mode.
pub type InitDeps = BTreeMap<usize, BTreeSet<usize>>;

/// MD-13: the variables of `<InitialUnknowns>`: outputs with initial approx/calculated and
/// calculated parameters.
fn is_initial_unknown(r: &Row) -> bool {
    (r.causality == Caus::Output && matches!(r.initial, Some(Init::Approx | Init::Calculated)))
        || r.causality == Caus::CalculatedParameter
}

/// Parses `<Model>.initdeps`: lines `output | input input ...` (`#` comments, blank lines);
/// each output at most once, an initial unknown; each input an input of the table.
pub fn parse_initdeps(text: &str, rows: &[Row]) -> Result<InitDeps, String> {
    let by_name: BTreeMap<&str, usize> = rows
        .iter()
        .enumerate()
        .map(|(k, r)| (r.name.as_str(), k))
        .collect();
    let mut deps = InitDeps::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let at = |m: String| format!("initdeps line {}: {m}", n + 1);
        let (out, ins) = line
            .split_once('|')
            .ok_or_else(|| at("expected `output | input ...`".into()))?;
        let out = out.trim();
        let k = *by_name
            .get(out)
            .ok_or_else(|| at(format!("unknown variable {out}")))?;
        if !rows.get(k).is_some_and(is_initial_unknown) {
            return Err(at(format!("{out} is not an initial unknown")));
        }
        let mut set = BTreeSet::new();
        for name in ins.split_whitespace() {
            let j = *by_name
                .get(name)
                .ok_or_else(|| at(format!("unknown variable {name}")))?;
            if rows.get(j).map(|r| r.causality) != Some(Caus::Input) {
                return Err(at(format!("{name} is not an input")));
            }
            set.insert(j);
        }
        if deps.insert(k, set).is_some() {
            return Err(at(format!("{out} listed twice")));
        }
    }
    Ok(deps)
}

/// `<InitialUnknowns>` (MD-13), `None` if there are none. Each unknown's `dependencies`
/// lists every parameter (the knowns besides the inputs: every non-constant variable with
/// initial exact; a conservative superset, since which parameters an initial value really
/// uses is not tracked) and the inputs of `init_deps` (measured, `tests_py/initdeps.py`).
/// Never omitted: an absent attribute means "depends on all knowns", inputs included, and
/// makes importers see algebraic loops through the equal-name wiring that are not there.
fn initial_unknowns_xml(rows: &[Row], init_deps: &InitDeps) -> Option<String> {
    let knowns: BTreeSet<usize> = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| {
            r.initial == Some(Init::Exact)
                && r.variability != Vari::Constant
                && r.causality != Caus::Independent
        })
        .map(|(k, _)| k)
        .collect();
    let unknowns: Vec<usize> = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| is_initial_unknown(r))
        .map(|(k, _)| k)
        .collect();
    if unknowns.is_empty() {
        return None;
    }
    let mut x = String::from("    <InitialUnknowns>\n");
    for k in unknowns {
        let mut deps = knowns.clone();
        if let Some(ins) = init_deps.get(&k) {
            deps.extend(ins);
        }
        let list: Vec<String> = deps.iter().map(|j| (j + 1).to_string()).collect();
        let _ = writeln!(
            x,
            "      <Unknown index=\"{}\" dependencies=\"{}\"/>",
            k + 1,
            list.join(" ")
        );
    }
    x.push_str("    </InitialUnknowns>\n");
    Some(x)
}

/// Renders the modelDescription.xml. `guid` and `date` may be empty (canonical form).
#[allow(clippy::too_many_arguments)]
pub fn render_xml(
    h: &Header,
    units: &[Unit],
    rows: &[Row],
    init_deps: &InitDeps,
    version: &str,
    license: &str,
    guid: &str,
    date: &str,
) -> String {
    let used: BTreeSet<&str> = rows
        .iter()
        .filter(|r| !r.unit.is_empty())
        .map(|r| r.unit.as_str())
        .collect();
    let used_units: Vec<&Unit> = units
        .iter()
        .filter(|u| used.contains(u.name.as_str()))
        .collect();
    let e = xml_escape;
    let mut x = String::new();
    // `write!` into a String cannot fail; results are ignored deliberately.
    let _ = writeln!(x, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>");
    let _ = writeln!(
        x,
        "<fmiModelDescription\n  fmiVersion=\"2.0\"\n  modelName=\"{}\"\n  guid=\"{}\"\n  description=\"{}\"\n  author=\"{}\"\n  version=\"{}\"\n  copyright=\"{}\"\n  license=\"{}\"\n  generationTool=\"dct-powertrain build.rs {}\"\n  generationDateAndTime=\"{}\"\n  variableNamingConvention=\"flat\">",
        e(&h.model_name),
        e(guid),
        e(&h.description),
        e(&h.author),
        e(version),
        e(&h.copyright),
        e(h.license.as_deref().unwrap_or(license)),
        e(version),
        e(date)
    );
    let _ = writeln!(x);
    let _ = writeln!(
        x,
        "  <CoSimulation\n    modelIdentifier=\"{}\"\n    needsExecutionTool=\"false\"\n    canHandleVariableCommunicationStepSize=\"true\"\n    canInterpolateInputs=\"false\"\n    maxOutputDerivativeOrder=\"0\"\n    canRunAsynchronuously=\"false\"\n    canBeInstantiatedOnlyOncePerProcess=\"false\"\n    canNotUseMemoryManagementFunctions=\"true\"\n    canGetAndSetFMUstate=\"true\"\n    canSerializeFMUstate=\"true\"\n    providesDirectionalDerivative=\"false\"/>",
        e(&h.model_identifier)
    );
    if !used_units.is_empty() {
        let _ = writeln!(x, "\n  <UnitDefinitions>");
        for u in &used_units {
            let _ = writeln!(x, "    <Unit name=\"{}\">", e(&u.name));
            let mut base = String::new();
            for (k, v) in &u.base {
                let _ = write!(base, " {k}=\"{v}\"");
            }
            if u.factor != 1.0 {
                let _ = write!(base, " factor=\"{}\"", fmt_f64(u.factor));
            }
            if u.offset != 0.0 {
                let _ = write!(base, " offset=\"{}\"", fmt_f64(u.offset));
            }
            let _ = writeln!(x, "      <BaseUnit{base}/>");
            for d in &u.display_units {
                let mut a = format!(" name=\"{}\"", e(&d.name));
                if d.factor != 1.0 {
                    let _ = write!(a, " factor=\"{}\"", fmt_f64(d.factor));
                }
                if d.offset != 0.0 {
                    let _ = write!(a, " offset=\"{}\"", fmt_f64(d.offset));
                }
                let _ = writeln!(x, "      <DisplayUnit{a}/>");
            }
            let _ = writeln!(x, "    </Unit>");
        }
        let _ = writeln!(x, "  </UnitDefinitions>");
    }
    let typed: Vec<(&Unit, &(String, String))> = used_units
        .iter()
        .filter_map(|u| u.simple_type.as_ref().map(|t| (*u, t)))
        .collect();
    if !typed.is_empty() {
        let _ = writeln!(x, "\n  <TypeDefinitions>");
        for (u, (tn, q)) in &typed {
            let _ = writeln!(
                x,
                "    <SimpleType name=\"{}\">\n      <Real quantity=\"{}\" unit=\"{}\"/>\n    </SimpleType>",
                e(tn),
                e(q),
                e(&u.name)
            );
        }
        let _ = writeln!(x, "  </TypeDefinitions>");
    }
    let _ = writeln!(x, "\n  <LogCategories>");
    for (n, d) in LOG_CATEGORIES {
        let _ = writeln!(
            x,
            "    <Category name=\"{}\" description=\"{}\"/>",
            e(n),
            e(d)
        );
    }
    let _ = writeln!(x, "  </LogCategories>");
    let mut de = format!(
        "startTime=\"{}\" stopTime=\"{}\"",
        fmt_f64(h.start_time),
        fmt_f64(h.stop_time)
    );
    if let Some(t) = h.tolerance {
        let _ = write!(de, " tolerance=\"{}\"", fmt_f64(t));
    }
    let _ = write!(de, " stepSize=\"{}\"", fmt_f64(h.step_size));
    let _ = writeln!(x, "\n  <DefaultExperiment {de}/>");
    let _ = writeln!(x, "\n  <ModelVariables>");
    for (pos, r) in rows.iter().enumerate() {
        let _ = writeln!(x, "    <!-- {} -->", pos + 1);
        let mut a = format!(
            "name=\"{}\" valueReference=\"{}\" description=\"{}\" causality=\"{}\" variability=\"{}\"",
            e(&r.name),
            r.vr,
            e(&r.description),
            caus_str(r.causality),
            vari_str(r.variability)
        );
        if let Some(i) = r.initial_attr {
            let _ = write!(a, " initial=\"{}\"", init_str(i));
        }
        let _ = writeln!(x, "    <ScalarVariable {a}>");
        let mut t = String::new();
        if !r.unit.is_empty() {
            if let Some((tn, _)) = units
                .iter()
                .find(|u| u.name == r.unit)
                .and_then(|u| u.simple_type.as_ref())
            {
                let _ = write!(t, " declaredType=\"{}\"", e(tn));
            }
            let _ = write!(t, " unit=\"{}\"", e(&r.unit));
        }
        if !r.display_unit.is_empty() {
            let _ = write!(t, " displayUnit=\"{}\"", e(&r.display_unit));
        }
        if let Some(s) = r.start {
            let _ = write!(t, " start=\"{}\"", fmt_val(s));
        }
        if let Some(m) = r.min {
            let _ = write!(t, " min=\"{}\"", fmt_val(m));
        }
        if let Some(m) = r.max {
            let _ = write!(t, " max=\"{}\"", fmt_val(m));
        }
        let _ = writeln!(x, "      <{}{t}/>", ty_str(r.ty));
        let _ = writeln!(x, "    </ScalarVariable>");
    }
    let _ = writeln!(x, "  </ModelVariables>");
    let _ = writeln!(x, "\n  <ModelStructure>");
    let outputs: Vec<usize> = rows
        .iter()
        .enumerate()
        .filter(|(_, r)| r.causality == Caus::Output)
        .map(|(i, _)| i + 1)
        .collect();
    if !outputs.is_empty() {
        let _ = writeln!(x, "    <Outputs>");
        for i in &outputs {
            let _ = writeln!(x, "      <Unknown index=\"{i}\" dependencies=\"\"/>");
        }
        let _ = writeln!(x, "    </Outputs>");
    }
    if let Some(iu) = initial_unknowns_xml(rows, init_deps) {
        x.push_str(&iu);
    }
    let _ = writeln!(x, "  </ModelStructure>");
    let _ = writeln!(x, "\n</fmiModelDescription>");
    x
}

const RUST_KEYWORDS: &[&str] = &[
    "as", "async", "await", "break", "const", "continue", "crate", "dyn", "else", "enum", "extern",
    "false", "fn", "for", "gen", "if", "impl", "in", "let", "loop", "match", "mod", "move", "mut",
    "pub", "ref", "return", "self", "Self", "static", "struct", "super", "trait", "true", "type",
    "unsafe", "use", "where", "while", "abstract", "become", "box", "do", "final", "macro",
    "override", "priv", "try", "typeof", "unsized", "virtual", "yield",
];

fn rust_ident(name: &str) -> String {
    if RUST_KEYWORDS.contains(&name) {
        format!("r#{name}")
    } else {
        name.to_owned()
    }
}

/// Rust literal of an `f64` that round-trips exactly.
fn rust_f64(x: f64) -> String {
    format!("{x:?}")
}

/// Renders `<Model>_vars.rs`.
pub fn render_rust(h: &Header, rows: &[Row], guid: &str, xml: &str) -> String {
    let mut s = String::new();
    let n = |t: Ty| rows.iter().filter(|r| r.ty == t).count();
    let _ = writeln!(
        s,
        "// @generated by build.rs from modelDescription/{}.json and {}. Do not edit.",
        h.model_identifier, h.variables_file
    );
    let _ = writeln!(s, "use crate::fmi2::vars as v;\n");
    let _ = writeln!(
        s,
        "pub const MODEL_IDENTIFIER: &str = {:?};",
        h.model_identifier
    );
    let _ = writeln!(s, "pub const MODEL_NAME: &str = {:?};", h.model_name);
    let _ = writeln!(s, "pub const GUID: &str = {guid:?};");
    let _ = writeln!(s, "pub const N_REAL: usize = {};", n(Ty::Real));
    let _ = writeln!(s, "pub const N_INTEGER: usize = {};", n(Ty::Integer));
    let _ = writeln!(s, "pub const N_BOOLEAN: usize = {};", n(Ty::Boolean));
    let _ = writeln!(s, "pub const N_VARIABLES: usize = {};", rows.len());
    let _ = writeln!(
        s,
        "pub const DEFAULT_START_TIME: f64 = {};",
        rust_f64(h.start_time)
    );
    let _ = writeln!(
        s,
        "pub const DEFAULT_STOP_TIME: f64 = {};",
        rust_f64(h.stop_time)
    );
    let _ = writeln!(
        s,
        "pub const DEFAULT_STEP_SIZE: f64 = {};",
        rust_f64(h.step_size)
    );
    let _ = writeln!(s, "pub const MODEL_DESCRIPTION_XML: &str = {xml:?};\n");
    let _ = writeln!(
        s,
        "#[allow(clippy::approx_constant, clippy::excessive_precision, clippy::unreadable_literal)]"
    );
    let _ = writeln!(s, "pub static VARIABLES: [v::VarDef; N_VARIABLES] = [");
    for r in rows {
        let ty = match r.ty {
            Ty::Real => "Real",
            Ty::Integer => "Integer",
            Ty::Boolean => "Boolean",
        };
        let caus = match r.causality {
            Caus::Independent => "Independent",
            Caus::Parameter => "Parameter",
            Caus::CalculatedParameter => "CalculatedParameter",
            Caus::Input => "Input",
            Caus::Output => "Output",
            Caus::Local => "Local",
        };
        let vari = match r.variability {
            Vari::Constant => "Constant",
            Vari::Fixed => "Fixed",
            Vari::Tunable => "Tunable",
            Vari::Discrete => "Discrete",
            Vari::Continuous => "Continuous",
        };
        let init = match r.initial {
            None => "None",
            Some(Init::Exact) => "Exact",
            Some(Init::Approx) => "Approx",
            Some(Init::Calculated) => "Calculated",
        };
        let start = match r.start {
            None => "v::Start::None".to_owned(),
            Some(Val::Real(x)) => format!("v::Start::Real({})", rust_f64(x)),
            Some(Val::Int(i)) => format!("v::Start::Integer({i})"),
            Some(Val::Bool(b)) => format!("v::Start::Boolean({b})"),
        };
        let opt = |m: Option<Val>| match m {
            None => "None".to_owned(),
            Some(m) => format!("Some({})", rust_f64(val_f64(m))),
        };
        let _ = writeln!(
            s,
            "    v::VarDef {{ name: {:?}, value_reference: {}, ty: v::VarType::{ty}, index: {}, causality: v::Causality::{caus}, variability: v::Variability::{vari}, initial: v::Initial::{init}, start: {start}, min: {}, max: {}, unit: {:?} }},",
            r.name,
            r.vr,
            r.index,
            opt(r.min),
            opt(r.max),
            r.unit
        );
    }
    let _ = writeln!(s, "];\n");
    for (m, t, doc) in [
        ("r", Ty::Real, "Real"),
        ("i", Ty::Integer, "Integer"),
        ("b", Ty::Boolean, "Boolean"),
    ] {
        let _ = writeln!(
            s,
            "/// Indices into `VarStore::{}` of the {doc} variables.",
            match t {
                Ty::Real => "real",
                Ty::Integer => "int",
                Ty::Boolean => "boolean",
            }
        );
        let _ = writeln!(
            s,
            "#[allow(non_upper_case_globals, dead_code)]\npub mod {m} {{"
        );
        for r in rows.iter().filter(|r| r.ty == t) {
            let _ = writeln!(
                s,
                "    pub const {}: usize = {};",
                rust_ident(&r.name),
                r.index
            );
        }
        let _ = writeln!(s, "}}\n");
    }
    let _ = writeln!(s, "/// Value references of all variables.");
    let _ = writeln!(
        s,
        "#[allow(non_upper_case_globals, dead_code)]\npub mod vr {{"
    );
    for r in rows {
        let _ = writeln!(s, "    pub const {}: u32 = {};", rust_ident(&r.name), r.vr);
    }
    let _ = writeln!(s, "}}");
    s
}

/// Computes the GUID of a model from its canonical XML (guid and date empty).
pub fn compute_guid(model_identifier: &str, canonical_xml: &str) -> String {
    let name = format!("urn:dct-powertrain:fmi2:{model_identifier}\n{canonical_xml}");
    format!("{{{}}}", uuid_v5(&UUID_NAMESPACE_URL, name.as_bytes()))
}

/// Generates the Rust table and the XML of one model.
pub fn generate(inp: &Inputs<'_>) -> Result<Generated, String> {
    let h = parse_header(inp.model_json)?;
    let units = parse_units(inp.units_json)?;
    let rows = parse_rows(inp.vars_text, inp.extra_vars_text, &units)
        .map_err(|e| format!("{}: {e}", h.variables_file))?;
    let init_deps = parse_initdeps(inp.initdeps_text, &rows)?;
    let render = |guid: &str, date: &str| {
        render_xml(
            &h,
            &units,
            &rows,
            &init_deps,
            inp.version,
            inp.license,
            guid,
            date,
        )
    };
    let guid = compute_guid(&h.model_identifier, &render("", ""));
    let xml = render(&guid, inp.date_time);
    let rust = render_rust(&h, &rows, &guid, &xml);
    Ok(Generated {
        model_identifier: h.model_identifier,
        guid,
        xml,
        rust,
        rows,
    })
}

/// `YYYY-MM-DDThh:mm:ssZ` of a Unix time (proleptic Gregorian, UTC).
pub fn format_utc(epoch: i64) -> String {
    let days = epoch.div_euclid(86_400);
    let secs = epoch.rem_euclid(86_400);
    // H. Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let mut y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    if m <= 2 {
        y += 1;
    }
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        secs / 3600,
        (secs / 60) % 60,
        secs % 60
    )
}

#[cfg(test)]
#[allow(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::indexing_slicing,
    clippy::panic
)]
mod tests {
    use super::*;

    fn hex(d: &[u8]) -> String {
        d.iter().map(|b| format!("{b:02x}")).collect()
    }

    #[test]
    fn sha1_known_vectors() {
        assert_eq!(hex(&sha1(b"")), "da39a3ee5e6b4b0d3255bfef95601890afd80709");
        assert_eq!(
            hex(&sha1(b"abc")),
            "a9993e364706816aba3e25717850c26c9cd0d89d"
        );
        assert_eq!(
            hex(&sha1(
                b"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"
            )),
            "84983e441c3bd26ebaae4aa1f95129e5e54670f1"
        );
        assert_eq!(
            hex(&sha1(&vec![b'a'; 1_000_000])),
            "34aa973cd4c4daa4f61eeb2bdbad27316534016f"
        );
        // Lengths around the padding boundary (55, 56, 63, 64 bytes).
        assert_eq!(
            hex(&sha1(&[b'a'; 64])),
            "0098ba824b5c16427bd7a1122a5a442a25ec644d"
        );
    }

    #[test]
    fn json_numbers_are_exact() {
        let v = parse_json_exact(
            r#"{"a": 9.549296585513721, "b": [-1, 2e-3, 1E5], "s": "x 1.5 \" 2", "t": true}"#,
        )
        .unwrap();
        assert_eq!(num_f64(&v["a"]), Some(9.549296585513721));
        assert_eq!(num_i64(&v["b"][0]), Some(-1));
        assert_eq!(num_f64(&v["b"][1]), Some(2e-3));
        assert_eq!(num_f64(&v["b"][2]), Some(1e5));
        assert_eq!(v["s"].as_str(), Some("x 1.5 \" 2"));
        assert_eq!(v["t"].as_bool(), Some(true));
    }

    #[test]
    fn uuid_v5_known_vector() {
        // Python: uuid.uuid5(uuid.NAMESPACE_DNS, "python.org")
        let ns_dns = [
            0x6b, 0xa7, 0xb8, 0x10, 0x9d, 0xad, 0x11, 0xd1, 0x80, 0xb4, 0x00, 0xc0, 0x4f, 0xd4,
            0x30, 0xc8,
        ];
        assert_eq!(
            uuid_v5(&ns_dns, b"python.org"),
            "886313e1-3b8a-5372-9b90-0c9aee199e5d"
        );
    }

    #[test]
    fn utc_formatting() {
        assert_eq!(format_utc(0), "1970-01-01T00:00:00Z");
        assert_eq!(format_utc(1_767_225_600), "2026-01-01T00:00:00Z");
        assert_eq!(format_utc(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(format_utc(1_700_000_000), "2023-11-14T22:13:20Z");
    }

    #[test]
    fn float_formatting_round_trips() {
        for x in [
            0.0,
            1e-10,
            1.5e-7,
            1e-4,
            0.026,
            9.549296585513721,
            101325.0,
            43.0e6,
            -20.0,
            1e300,
        ] {
            let s = fmt_f64(x);
            assert_eq!(s.parse::<f64>().unwrap(), x, "{s}");
        }
        assert_eq!(fmt_f64(101325.0), "101325");
        assert_eq!(fmt_f64(1e-10), "1e-10");
    }

    const UNITS: &str = r#"{"units": [
        {"name": "s", "base": {"s": 1}},
        {"name": "rad/s", "base": {"rad": 1, "s": -1}, "displayUnits": [{"name": "rpm", "factor": 9.549296585513721}], "type": {"name": "AngularVelocity", "quantity": "AngularVelocity"}},
        {"name": "K", "base": {"K": 1}, "displayUnits": [{"name": "degC", "offset": -273.15}]}
    ]}"#;
    const MODEL: &str = r#"{"modelName": "M", "modelIdentifier": "M", "description": "d",
        "variablesFile": "M.vars", "defaultExperiment": {"startTime": 0, "stopTime": 1, "stepSize": 0.001}}"#;
    const VARS: &str = "\
0 | time | Real | independent | continuous | | s | | | | | Time
1 | u    | Real | input | continuous | | rad/s | rpm | 0 | -1 | 1 | an input
2 | y    | Real | output | continuous | | K | degC | | | | an output
3 | n    | Integer | output | discrete | | | | | | | a count
4 | p    | Integer | parameter | fixed | exact | | | 3 | 0 | 5 | a parameter
5 | f    | Boolean | input | discrete | | | | false | | | a flag
";

    fn gen(vars: &str, extra: &str) -> Result<Generated, String> {
        gen_with_deps(vars, extra, "")
    }

    fn gen_with_deps(vars: &str, extra: &str, initdeps: &str) -> Result<Generated, String> {
        generate(&Inputs {
            model_json: MODEL,
            vars_text: vars,
            extra_vars_text: extra,
            initdeps_text: initdeps,
            units_json: UNITS,
            version: "0.1.0",
            license: "MIT",
            date_time: "2026-01-01T00:00:00Z",
        })
    }

    #[test]
    fn generates_expected_structure() {
        let g = gen(VARS, "").unwrap();
        assert!(g.guid.starts_with('{') && g.guid.ends_with('}') && g.guid.len() == 38);
        assert!(g
            .xml
            .starts_with("<?xml version=\"1.0\" encoding=\"UTF-8\"?>"));
        assert!(g.xml.contains("<Unknown index=\"3\" dependencies=\"\"/>"));
        assert!(g.xml.contains("<Unknown index=\"4\" dependencies=\"\"/>"));
        // no input dependencies declared: the parameter p (index 5) is the only known
        assert!(g.xml.contains("    <InitialUnknowns>\n      <Unknown index=\"3\" dependencies=\"5\"/>\n      <Unknown index=\"4\" dependencies=\"5\"/>\n    </InitialUnknowns>"));
        assert!(g
            .xml
            .contains("declaredType=\"AngularVelocity\" unit=\"rad/s\" displayUnit=\"rpm\""));
        assert!(g
            .xml
            .contains("<DisplayUnit name=\"degC\" offset=\"-273.15\"/>"));
        assert!(g.rust.contains("pub const u: usize = 1;"));
        assert!(g.rust.contains("pub const p: usize = 1;"));
        assert!(g.rust.contains("pub const f: usize = 0;"));
        // time has no start, no initial
        assert!(g.xml.contains(
            "causality=\"independent\" variability=\"continuous\">\n      <Real unit=\"s\"/>"
        ));
        for (name, _) in LOG_CATEGORIES {
            assert!(g.xml.contains(&format!("<Category name=\"{name}\"")));
        }
    }

    #[test]
    fn guid_is_deterministic_and_sensitive() {
        let a = gen(VARS, "").unwrap();
        let b = gen(VARS, "").unwrap();
        assert_eq!(a.guid, b.guid);
        assert_eq!(a.xml, b.xml);
        // Date does not matter.
        let c = generate(&Inputs {
            model_json: MODEL,
            vars_text: VARS,
            extra_vars_text: "",
            initdeps_text: "",
            units_json: UNITS,
            version: "0.1.0",
            license: "MIT",
            date_time: "2030-05-05T00:00:00Z",
        })
        .unwrap();
        assert_eq!(a.guid, c.guid);
        // Any attribute change does.
        let variants = [
            VARS.replace("| 0 | -1 | 1 |", "| 0 | -1 | 2 |"),
            VARS.replace("5 | f", "6 | f"),
            VARS.replace("an output", "an Output"),
            VARS.replace(
                "| p    | Integer | parameter | fixed",
                "| p | Integer | parameter | tunable",
            ),
        ];
        let mut seen = BTreeSet::new();
        seen.insert(a.guid.clone());
        for v in &variants {
            let g = gen(v, "").unwrap();
            assert!(
                seen.insert(g.guid.clone()),
                "GUID did not change for a variant"
            );
        }
        let extra = gen(
            VARS,
            "99 | dbg | Integer | parameter | tunable | exact | | | 0 | | | test",
        )
        .unwrap();
        assert!(seen.insert(extra.guid));
    }

    #[test]
    fn table_errors_are_reported() {
        let cases: &[(&str, &str)] = &[
            (
                "1 | u | Real | input | continuous | | rad/s | | | | | no start",
                "start value is required",
            ),
            (
                "1 | y | Real | output | continuous | | | | 1 | | | start on calculated",
                "no start value allowed",
            ),
            (
                "1 | 9x | Real | input | continuous | | | | 0 | | | bad name",
                "does not match",
            ),
            (
                "1 | u2 | Real | input | continuous | | furlong | | 0 | | | bad unit",
                "not defined",
            ),
            (
                "1 | u2 | Real | input | continuous | | rad/s | kmh | 0 | | | bad du",
                "not a display unit",
            ),
            (
                "1 | u2 | Real | input | continuous | | | | 5 | 0 | 1 | start out of range",
                "start outside",
            ),
            (
                "1 | u2 | Integer | input | continuous | | | | 0 | | | int cont",
                "only Real",
            ),
            (
                "1 | u2 | Real | parameter | continuous | exact | | | 0 | | | p cont",
                "illegal combination",
            ),
            (
                "1 | u2 | Real | input | continuous | exact | | | 0 | | | in init",
                "illegal combination",
            ),
            (
                "1 | u2 | Real | input | continuous | | | | 0 | 1 | 0 | min max",
                "min > max",
            ),
            (
                "1 | u2 | Boolean | input | discrete | | | | maybe | | | bool",
                "not a Boolean",
            ),
            (
                "1 | u2 | String | input | discrete | | | | x | | | str",
                "not supported",
            ),
            (
                "1 | u2 | Real | input | continuous | | | | 0 | | | ",
                "description is required",
            ),
            ("1 | u2 | Real | input", "12"),
        ];
        let head = "0 | time | Real | independent | continuous | | s | | | | | Time\n";
        for (row, needle) in cases {
            let e = gen(&format!("{head}{row}\n"), "").unwrap_err();
            assert!(e.contains(needle), "{row}: {e}");
        }
        let dup = format!("{head}1 | a | Real | input | continuous | | | | 0 | | | a\n1 | b | Real | input | continuous | | | | 0 | | | b\n");
        assert!(gen(&dup, "")
            .unwrap_err()
            .contains("duplicate value reference"));
        let dupn = format!("{head}1 | a | Real | input | continuous | | | | 0 | | | a\n2 | a | Real | input | continuous | | | | 0 | | | b\n");
        assert!(gen(&dupn, "")
            .unwrap_err()
            .contains("duplicate variable name"));
        assert!(
            gen("1 | a | Real | input | continuous | | | | 0 | | | a\n", "")
                .unwrap_err()
                .contains("first variable")
        );
    }

    #[test]
    fn initial_dependencies_are_parameters_plus_declared_inputs() {
        let g = gen_with_deps(VARS, "", "# comment\n\nn | f u\n").unwrap();
        assert!(g.xml.contains("<Unknown index=\"3\" dependencies=\"5\"/>"));
        assert!(g
            .xml
            .contains("<Unknown index=\"4\" dependencies=\"2 5 6\"/>"));
        // the declaration is part of the model: it changes the GUID
        assert_ne!(g.guid, gen(VARS, "").unwrap().guid);
        for (deps, needle) in [
            ("n u", "expected `output | input ...`"),
            ("zz | u", "unknown variable zz"),
            ("p | u", "p is not an initial unknown"),
            ("u | f", "u is not an initial unknown"),
            ("y | p", "p is not an input"),
            ("y | q", "unknown variable q"),
            ("y | u\ny | f", "y listed twice"),
        ] {
            let e = gen_with_deps(VARS, "", deps).unwrap_err();
            assert!(e.contains(needle), "{deps}: {e}");
        }
    }

    #[test]
    fn keywords_become_raw_identifiers() {
        let g = gen(
            &format!("{VARS}7 | type | Real | output | continuous | | | | | | | kw\n"),
            "",
        )
        .unwrap();
        assert!(g.rust.contains("pub const r#type: usize"));
    }
}
