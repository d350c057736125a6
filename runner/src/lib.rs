//! The native closed-loop runner (issue 19 item 1): loads the packed `DctPlant.fmu` and
//! `DctController.fmu` through the `fmi` crate's FMI 2 importer and runs them wired by equal
//! names with exactly the communication of `tools/closed_loop.py::run_closed_loop`
//! (interface.md): Jacobi coupling at a fixed step, the controller first, then the plant, both
//! from the values of the last communication point; every controller input but the `drv_*` ones
//! is the plant output of the same name, every controller output that is a plant input drives
//! it; `veh_brake_torque_cmd` = brake_torque_max × drv_brake and `veh_grade` from the scenario.
//! Both FMUs start at their defaults, then the scenario's start values.
//!
//! The log (time, driver inputs, wired signals, plant truth, controller diagnostics) is written
//! as a `.npy` file of one structured record per communication point (see [`npy`]). A run in
//! progress is a [`Loop`]; `Options::restore_every` continues it in fresh instances restored
//! from the serialized states, and [`soak`] steps a restored loop in lockstep with an
//! uninterrupted one.

pub mod npy;
pub mod soak;

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, FmuState, InstanceCS};
use fmi::schema::fmi2::{Causality, ScalarVariableElement};
use fmi::traits::{FmiImport, FmiStatus};
use serde_json::Value;
use std::collections::HashMap;
use std::fmt;
use std::path::Path;
use std::time::Instant;

/// Plant ground truth logged beside the wired signals (closed_loop.PLANT_TRUTH).
pub const PLANT_TRUTH: &[&str] = &[
    "veh_v",
    "veh_a",
    "veh_x",
    "dct_gear_1",
    "dct_gear_2",
    "clu1_stuck",
    "clu2_stuck",
    "clu1_T",
    "clu2_T",
    "clu1_slip",
    "clu2_slip",
    "dct_T_halfshaft",
    "eng_running",
    "dct_tieup_fault",
    "eng_torque_brake",
    "syn_clash",
    "clu1_P",
    "clu2_P",
];
/// Driver inputs held between breakpoints (closed_loop.HELD); the others are linear.
pub const HELD: &[&str] = &["drv_selector", "drv_tip", "drv_shift_force"];
/// Plant brake torque at drv_brake = 1 of a scenario file (scenario_file.BRAKE_TORQUE_MAX).
pub const BRAKE_TORQUE_MAX: f64 = 4000.0;

/// Anything that stops a run: a file, a scenario, an FMU call. The message says which.
#[derive(Debug, Clone, PartialEq)]
pub struct RunError(pub String);

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for RunError {}

fn err<T>(msg: impl Into<String>) -> Result<T, RunError> {
    Err(RunError(msg.into()))
}

/// Loads a packed FMU through the `fmi` crate (it extracts the archive into a temp dir that
/// lives as long as the returned import).
pub fn import(path: &Path) -> Result<Fmi2Import, RunError> {
    fmi::import::from_path(path).map_err(|e| RunError(format!("{}: {e}", path.display())))
}

/// The FMU's shared library, loaded once more and held: the `fmi` crate loads the library
/// with each instance and unloads it with the instance's end, so without a holder every run
/// of a `--serve` process loads, relocates and initialises the library again and loses what
/// the library keeps between its instances (the plant's asperity-table nodes). Drop it
/// after the last instance.
pub struct LoadedLibrary(#[allow(dead_code)] <Fmi2Import as FmiImport>::Binding);

pub fn keep_loaded(imp: &Fmi2Import) -> Result<LoadedLibrary, RunError> {
    let md = imp.model_description();
    let Some(cs) = md.co_simulation.as_ref() else {
        return err(format!("{}: no CoSimulation interface", md.model_name));
    };
    imp.binding(&cs.model_identifier)
        .map(LoadedLibrary)
        .map_err(|e| RunError(format!("{}: loading its library: {e}", md.model_name)))
}

#[derive(Clone, Copy, PartialEq, Debug)]
pub enum Ty {
    Real,
    Integer,
    Boolean,
}

#[derive(Clone, Debug)]
pub struct Var {
    pub name: String,
    pub vr: u32,
    pub ty: Ty,
    pub causality: Causality,
}

pub fn variables(imp: &Fmi2Import) -> Vec<Var> {
    imp.model_description()
        .get_model_variables()
        .filter_map(|v| {
            let ty = match v.elem {
                ScalarVariableElement::Real(_) => Ty::Real,
                ScalarVariableElement::Integer(_) => Ty::Integer,
                ScalarVariableElement::Boolean(_) => Ty::Boolean,
                _ => return None,
            };
            Some(Var {
                name: v.name.clone(),
                vr: v.value_reference,
                ty,
                causality: v.causality.clone(),
            })
        })
        .collect()
}

/// The names of an FMU's variables of one causality, in the model description's order.
pub fn import_names(imp: &Fmi2Import, causality: Causality) -> Vec<String> {
    variables(imp)
        .into_iter()
        .filter(|v| v.causality == causality)
        .map(|v| v.name)
        .collect()
}

fn enable_logging(inst: &mut InstanceCS, who: &str) -> Result<(), RunError> {
    inst.set_debug_logging(true, LOGGED_CATEGORIES)
        .map_err(|e| fmi_err(who, "fmi2SetDebugLogging", e))?;
    Ok(())
}

/// One slave: an instance and its variables by name.
pub struct Slave {
    pub inst: InstanceCS,
    pub name: String,
    vars: Vec<Var>,
    by_name: HashMap<String, usize>,
    /// the one FMU state [`Slave::serialize`] captures into (fmi2GetFMUstate overwrites it)
    state: Option<FmuState>,
}

/// Value references of a list of names grouped by type, with each one's position in the list.
pub struct Getter {
    groups: [(Vec<u32>, Vec<usize>); 3],
    n: usize,
}

fn fmi_err(who: &str, call: &str, e: impl fmt::Display) -> RunError {
    RunError(format!("{who}: {call}: {e}"))
}

impl Slave {
    /// Instantiated, experiment set up at t = 0, `start` values set, in Initialization Mode.
    pub fn new(imp: &Fmi2Import, name: &str, start: &[(String, f64)]) -> Result<Slave, RunError> {
        let mut inst = imp
            .instantiate_cs(name, false, false)
            .map_err(|e| fmi_err(name, "fmi2Instantiate", e))?;
        inst.setup_experiment(None, 0.0, None)
            .map_err(|e| fmi_err(name, "fmi2SetupExperiment", e))?;
        let vars = variables(imp);
        let by_name = vars
            .iter()
            .enumerate()
            .map(|(k, v)| (v.name.clone(), k))
            .collect();
        let mut s = Slave {
            inst,
            name: name.to_owned(),
            vars,
            by_name,
            state: None,
        };
        s.set(start)?;
        s.inst
            .enter_initialization_mode()
            .map_err(|e| fmi_err(name, "fmi2EnterInitializationMode", e))?;
        Ok(s)
    }

    /// fmi2SetDebugLogging(true, [`LOGGED_CATEGORIES`]).
    pub fn log_categories(&mut self) -> Result<(), RunError> {
        enable_logging(&mut self.inst, &self.name)
    }

    /// The instance's FMU state now, serialized: fmi2GetFMUstate (into the state captured
    /// before, so a long run holds one), fmi2SerializedFMUstateSize, fmi2SerializeFMUstate.
    pub fn serialize(&mut self) -> Result<Vec<u8>, RunError> {
        let who = self.name.as_str();
        let state = match self.state.take() {
            Some(st) => {
                self.inst
                    .update_fmu_state(&st)
                    .ok()
                    .map_err(|e| fmi_err(who, "fmi2GetFMUstate", e))?;
                st
            }
            None => self
                .inst
                .get_fmu_state()
                .map_err(|e| fmi_err(who, "fmi2GetFMUstate", e))?,
        };
        let bytes = self
            .inst
            .serialize_fmu_state(&state)
            .map_err(|e| fmi_err(who, "fmi2SerializeFMUstate", e));
        self.state = Some(state);
        bytes
    }

    /// Continues in a fresh instance of `imp` restored from `bytes` (fmi2Instantiate, with
    /// `logging` the debug logging of [`Slave::log_categories`], fmi2DeSerializeFMUstate,
    /// fmi2SetFMUstate); the old instance is freed (with its captured state).
    pub fn reincarnate(
        &mut self,
        imp: &Fmi2Import,
        bytes: &[u8],
        logging: bool,
    ) -> Result<(), RunError> {
        let who = self.name.as_str();
        let mut inst = imp
            .instantiate_cs(who, false, false)
            .map_err(|e| fmi_err(who, "fmi2Instantiate", e))?;
        if logging {
            enable_logging(&mut inst, who)?;
        }
        let restored = inst
            .deserialize_fmu_state(bytes)
            .map_err(|e| fmi_err(who, "fmi2DeSerializeFMUstate", e))?;
        inst.set_fmu_state(&restored)
            .ok()
            .map_err(|e| fmi_err(who, "fmi2SetFMUstate", e))?;
        self.state = None;
        self.inst = inst;
        Ok(())
    }

    pub fn var(&self, name: &str) -> Result<&Var, RunError> {
        match self.by_name.get(name) {
            Some(k) => Ok(&self.vars[*k]),
            None => err(format!("{}: no variable {name:?}", self.name)),
        }
    }

    pub fn names(&self, causality: Causality) -> Vec<String> {
        self.vars
            .iter()
            .filter(|v| v.causality == causality)
            .map(|v| v.name.clone())
            .collect()
    }

    pub fn has(&self, name: &str) -> bool {
        self.by_name.contains_key(name)
    }

    /// Sets values grouped by type, as closed_loop._Fmu.set does (int(), bool() of the float).
    pub fn set(&mut self, values: &[(String, f64)]) -> Result<(), RunError> {
        let mut groups: [(Vec<u32>, Vec<f64>); 3] = Default::default();
        for (n, x) in values {
            let v = self.var(n)?;
            groups[v.ty as usize].0.push(v.vr);
            groups[v.ty as usize].1.push(*x);
        }
        let [(rv, rx), (iv, ix), (bv, bx)] = &groups;
        let who = self.name.as_str();
        if !rv.is_empty() {
            self.inst
                .set_real(rv, rx)
                .map_err(|e| fmi_err(who, "fmi2SetReal", e))?;
        }
        if !iv.is_empty() {
            let ix: Vec<i32> = ix.iter().map(|x| x.trunc() as i32).collect();
            self.inst
                .set_integer(iv, &ix)
                .map_err(|e| fmi_err(who, "fmi2SetInteger", e))?;
        }
        if !bv.is_empty() {
            let bx: Vec<i32> = bx.iter().map(|x| i32::from(*x != 0.0)).collect();
            self.inst
                .set_boolean(bv, &bx)
                .map_err(|e| fmi_err(who, "fmi2SetBoolean", e))?;
        }
        Ok(())
    }

    /// Sets the values of a getter's names (in that order): one set call per type.
    pub fn set_values(&mut self, g: &Getter, values: &[f64]) -> Result<(), RunError> {
        let [(rv, rk), (iv, ik), (bv, bk)] = &g.groups;
        let who = self.name.as_str();
        if !rv.is_empty() {
            let x: Vec<f64> = rk.iter().map(|k| values[*k]).collect();
            self.inst
                .set_real(rv, &x)
                .map_err(|e| fmi_err(who, "fmi2SetReal", e))?;
        }
        if !iv.is_empty() {
            let x: Vec<i32> = ik.iter().map(|k| values[*k].trunc() as i32).collect();
            self.inst
                .set_integer(iv, &x)
                .map_err(|e| fmi_err(who, "fmi2SetInteger", e))?;
        }
        if !bv.is_empty() {
            let x: Vec<i32> = bk.iter().map(|k| i32::from(values[*k] != 0.0)).collect();
            self.inst
                .set_boolean(bv, &x)
                .map_err(|e| fmi_err(who, "fmi2SetBoolean", e))?;
        }
        Ok(())
    }

    /// Value references of `names` grouped by type (for [`Slave::get`] and
    /// [`Slave::set_values`]).
    pub fn getter(&self, names: &[String]) -> Result<Getter, RunError> {
        let mut groups: [(Vec<u32>, Vec<usize>); 3] = Default::default();
        for (k, n) in names.iter().enumerate() {
            let v = self.var(n)?;
            let g = &mut groups[v.ty as usize];
            g.0.push(v.vr);
            g.1.push(k);
        }
        Ok(Getter {
            groups,
            n: names.len(),
        })
    }

    /// The values of a getter's names as f64, in their order (one get call per type).
    pub fn get(&mut self, g: &Getter) -> Result<Vec<f64>, RunError> {
        let mut out = vec![0.0; g.n];
        let [(rv, rk), (iv, ik), (bv, bk)] = &g.groups;
        let who = self.name.as_str();
        if !rv.is_empty() {
            let mut x = vec![0.0; rv.len()];
            self.inst
                .get_real(rv, &mut x)
                .map_err(|e| fmi_err(who, "fmi2GetReal", e))?;
            rk.iter().zip(x).for_each(|(k, x)| out[*k] = x);
        }
        for (vrs, ks, boolean) in [(iv, ik, false), (bv, bk, true)] {
            if vrs.is_empty() {
                continue;
            }
            let mut x = vec![0; vrs.len()];
            if boolean {
                self.inst
                    .get_boolean(vrs, &mut x)
                    .map_err(|e| fmi_err(who, "fmi2GetBoolean", e))?;
            } else {
                self.inst
                    .get_integer(vrs, &mut x)
                    .map_err(|e| fmi_err(who, "fmi2GetInteger", e))?;
            }
            ks.iter().zip(x).for_each(|(k, x)| out[*k] = f64::from(x));
        }
        Ok(out)
    }
}

/// A drive: driver and road inputs as (time, value) breakpoints, linear between them except
/// the held ones (closed_loop.series_value), start values of either FMU, and sensor faults
/// the master injects into the plant → controller signals.
#[derive(Clone, Debug, Default)]
pub struct Scenario {
    pub duration: f64,
    pub brake_torque_max: f64,
    pub series: Vec<(String, Vec<(f64, f64)>)>,
    pub plant_start: Vec<(String, f64)>,
    pub controller_start: Vec<(String, f64)>,
    pub sensor_faults: Vec<SensorFault>,
}

/// What a faulty sensor reads instead of the plant output (issue 18 item 6, E13).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FaultKind {
    /// Stuck at the last value the controller read before `t`.
    Stuck,
    /// The plant output plus `value`.
    Offset(f64),
    /// The plant output plus white Gaussian noise of σ = `value`, seeded.
    Noise(f64, u64),
    /// 0.
    Zero,
}

/// A sensor fault from time `t` on (the first communication point at or after it) on the
/// controller input `name` (a wired plant output).
#[derive(Clone, Debug, PartialEq)]
pub struct SensorFault {
    pub name: String,
    pub t: f64,
    pub kind: FaultKind,
}

impl SensorFault {
    /// {"name", "t", "kind": "stuck" | "offset" | "noise" | "zero", "value" (offset, σ),
    /// "seed" (noise, default 1)}.
    pub fn from_json(v: &Value) -> Result<SensorFault, RunError> {
        let Value::Object(m) = v else {
            return err(format!("sensor_faults: {v} is not an object"));
        };
        for k in m.keys() {
            if !["name", "t", "kind", "value", "seed"].contains(&k.as_str()) {
                return err(format!("sensor_faults: unknown key {k:?}"));
            }
        }
        let name = m
            .get("name")
            .and_then(Value::as_str)
            .ok_or_else(|| RunError("sensor_faults: no \"name\"".into()))?
            .to_owned();
        let t = number(m.get("t").unwrap_or(&Value::Null), "sensor_faults.t")?;
        let value = || {
            number(
                m.get("value").unwrap_or(&Value::Null),
                "sensor_faults.value",
            )
        };
        let kind = match m.get("kind").and_then(Value::as_str) {
            Some("stuck") => FaultKind::Stuck,
            Some("zero") => FaultKind::Zero,
            Some("offset") => FaultKind::Offset(value()?),
            Some("noise") => {
                let seed = match m.get("seed") {
                    None => 1,
                    Some(x) => x
                        .as_u64()
                        .ok_or_else(|| RunError(format!("sensor_faults.seed: {x}")))?,
                };
                FaultKind::Noise(value()?, seed)
            }
            other => return err(format!("sensor_faults.kind: {other:?}")),
        };
        Ok(SensorFault { name, t, kind })
    }
}

/// splitmix64: the noise generator of [`FaultKind::Noise`] (deterministic per seed).
fn splitmix(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A standard normal sample (Box–Muller on two uniforms in (0, 1]).
fn gauss(state: &mut u64) -> f64 {
    let u = |s: &mut u64| ((splitmix(s) >> 11) as f64 + 1.0) / (1u64 << 53) as f64;
    let (a, b) = (u(state), u(state));
    (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
}

/// A running fault: its input's position, the stuck value, the noise state.
struct ActiveFault {
    index: usize,
    t: f64,
    kind: FaultKind,
    held: Option<f64>,
    rng: u64,
}

impl ActiveFault {
    fn apply(&mut self, t: f64, x: &mut f64) {
        if t < self.t - 1e-9 {
            return;
        }
        *x = match self.kind {
            FaultKind::Stuck => *self.held.get_or_insert(*x),
            FaultKind::Offset(b) => *x + b,
            FaultKind::Noise(sigma, _) => *x + sigma * gauss(&mut self.rng),
            FaultKind::Zero => 0.0,
        };
    }
}

fn number(v: &Value, what: &str) -> Result<f64, RunError> {
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        _ => err(format!("{what}: {v} is not a finite number")),
    }
}

fn starts(v: Option<&Value>, what: &str) -> Result<Vec<(String, f64)>, RunError> {
    match v {
        None | Some(Value::Null) => Ok(Vec::new()),
        Some(Value::Object(m)) => m
            .iter()
            .map(|(k, x)| Ok((k.clone(), number(x, &format!("{what}.{k}"))?)))
            .collect(),
        Some(other) => err(format!("{what}: {other} is not an object of name: value")),
    }
}

impl Scenario {
    /// The scenario dict of closed_loop.run_closed_loop as JSON: "duration",
    /// "brake_torque_max", "plant_start" / "controller_start" ({name: value}) and a series
    /// [[t, v], ...] for any drv_* input and "veh_grade", "sensor_faults" (a list of
    /// [`SensorFault::from_json`]). Keys the runner does not play
    /// (set_at, sensor_bias, ...) are an error, not silently ignored.
    pub fn from_json(v: &Value) -> Result<Scenario, RunError> {
        let Value::Object(m) = v else {
            return err("scenario: not a JSON object");
        };
        let mut sc = Scenario {
            duration: 5.0,
            brake_torque_max: BRAKE_TORQUE_MAX,
            ..Scenario::default()
        };
        for (k, x) in m {
            match k.as_str() {
                "duration" => sc.duration = number(x, "duration")?,
                "brake_torque_max" => sc.brake_torque_max = number(x, "brake_torque_max")?,
                "plant_start" => sc.plant_start = starts(Some(x), "plant_start")?,
                "controller_start" => sc.controller_start = starts(Some(x), "controller_start")?,
                "sensor_faults" => {
                    let Some(list) = x.as_array() else {
                        return err("sensor_faults: not a list");
                    };
                    sc.sensor_faults = list
                        .iter()
                        .map(SensorFault::from_json)
                        .collect::<Result<_, _>>()?;
                }
                name if name.starts_with("drv_") || name == "veh_grade" => {
                    let Some(points) = x.as_array().filter(|p| !p.is_empty()) else {
                        return err(format!("{name}: not a non-empty list of [t, value]"));
                    };
                    let mut pts: Vec<(f64, f64)> = Vec::with_capacity(points.len());
                    for p in points {
                        match p.as_array().map(Vec::as_slice) {
                            Some([t, y]) => pts.push((number(t, name)?, number(y, name)?)),
                            _ => return err(format!("{name}: {p} is not a pair [t, value]")),
                        }
                        if let [.., a, b] = pts.as_slice() {
                            if b.0 < a.0 {
                                return err(format!("{name}: time goes back at {p}"));
                            }
                        }
                    }
                    sc.series.push((name.to_owned(), pts));
                }
                other => return err(format!("scenario: unknown or unsupported key {other:?}")),
            }
        }
        if sc.duration <= 0.0 {
            return err(format!("duration: {} is not > 0", sc.duration));
        }
        Ok(sc)
    }

    /// A scenario file (tools/scenario_file.py format: a header `time,<column>,...`, one row
    /// per breakpoint, `#` comment lines, blank lines ignored) as closed_loop.scenario_from_file
    /// reads it: duration = the last time, drv_brake = 1 is BRAKE_TORQUE_MAX. Columns and values
    /// are range-checked by tools/scenario_file.py; here a cell that does not parse, a row of the
    /// wrong length or a time going back is an error naming the line.
    pub fn from_csv(text: &str, source: &str) -> Result<Scenario, RunError> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(k, l)| (k + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((hl, header)) = lines.next() else {
            return err(format!("{source}: no header line"));
        };
        let cols: Vec<&str> = header.split(',').map(str::trim).collect();
        if cols[0] != "time" || cols.len() < 2 {
            return err(format!(
                "{source}, line {hl}: the header must be time,<column>,..."
            ));
        }
        let mut series: Vec<(String, Vec<(f64, f64)>)> = cols[1..]
            .iter()
            .map(|c| ((*c).to_owned(), Vec::new()))
            .collect();
        let mut t_last = f64::NEG_INFINITY;
        for (ln, line) in lines {
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            if cells.len() != cols.len() {
                return err(format!(
                    "{source}, line {ln}: {} cells, the header has {}",
                    cells.len(),
                    cols.len()
                ));
            }
            let mut row = Vec::with_capacity(cells.len());
            for (c, cell) in cols.iter().zip(&cells) {
                match cell.parse::<f64>() {
                    Ok(x) if x.is_finite() => row.push(x),
                    _ => {
                        return err(format!(
                            "{source}, line {ln}, column {c:?}: {cell:?} is not a finite number"
                        ))
                    }
                }
            }
            if row[0] < t_last {
                return err(format!("{source}, line {ln}: time goes back"));
            }
            t_last = row[0];
            for (s, x) in series.iter_mut().zip(&row[1..]) {
                s.1.push((row[0], *x));
            }
        }
        if !t_last.is_finite() || t_last <= 0.0 {
            return err(format!("{source}: no rows up to a time > 0"));
        }
        Ok(Scenario {
            duration: t_last,
            brake_torque_max: BRAKE_TORQUE_MAX,
            series,
            ..Scenario::default()
        })
    }

    /// A scenario file by its extension: `.json` or the CSV format.
    pub fn load(path: &Path) -> Result<Scenario, RunError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| RunError(format!("{}: {e}", path.display())))?;
        let source = path.display().to_string();
        if path.extension().is_some_and(|e| e == "json") {
            let v: Value = serde_json::from_str(&text)
                .map_err(|e| RunError(format!("{source}: not JSON: {e}")))?;
            Scenario::from_json(&v).map_err(|e| RunError(format!("{source}: {e}")))
        } else {
            Scenario::from_csv(&text, &source)
        }
    }

    fn series(&self, name: &str) -> Option<&[(f64, f64)]> {
        self.series
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| p.as_slice())
    }
}

/// Breakpoints (t, value) of one input series.
type Points<'a> = &'a [(f64, f64)];

/// The value at t: that of the first window (t0, t1) with t < t1, linear in it (held: v0);
/// a binary search, so a long (repeated) drive costs no more per step than a short one.
pub fn series_value(points: &[(f64, f64)], t: f64, held: bool) -> f64 {
    if t <= points[0].0 {
        return points[0].1;
    }
    // the first breakpoint after t; t > t_0, so j >= 1
    let j = points.partition_point(|p| p.0 <= t);
    let Some(&(t1, v1)) = points.get(j) else {
        return points[points.len() - 1].1;
    };
    let (t0, v0) = points[j - 1];
    if held || t1 <= t0 {
        return v0;
    }
    let a = (t - t0) / (t1 - t0);
    v0 * (1.0 - a) + v1 * a
}

/// The logged run: column names and one row per communication point.
pub struct Log {
    pub names: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

impl Log {
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let j = self.names.iter().position(|n| n == name)?;
        Some(self.rows.iter().map(|r| r[j]).collect())
    }
}

/// How to run: the communication step, extra plant outputs to log, `no_op_steps`, which
/// replaces both fmi2DoStep calls by a no-op FMI call (fmi2GetRealStatus, as closed_loop.py's
/// `no_op_steps`): the master's own cost with the same exchange of values, and
/// `restore_every` [s]: at every multiple of it (after t = 0) both FMUs' states are serialized
/// and the run continues in fresh instances restored from the bytes (the old ones freed).
#[derive(Clone, Debug)]
pub struct Options {
    pub step: f64,
    pub record: Vec<String>,
    pub no_op_steps: bool,
    pub restore_every: Option<f64>,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            step: 1e-3,
            record: Vec::new(),
            no_op_steps: false,
            restore_every: None,
        }
    }
}

/// A finished (or failed) run: the log up to the last communication point reached, the error
/// that stopped it (None: it ran to the end) and the wall time of the stepping loop.
pub struct Run {
    pub log: Log,
    pub error: Option<String>,
    pub loop_seconds: f64,
    pub steps: usize,
}

struct Wiring {
    to_ctl: Vec<String>,
    to_plant: Vec<String>,
    drv: Vec<String>,
    p_names: Vec<String>,
    c_names: Vec<String>,
}

fn wiring(plant: &Slave, ctl: &Slave, record: &[String]) -> Wiring {
    let p_out = plant.names(Causality::Output);
    let p_in = plant.names(Causality::Input);
    let c_in = ctl.names(Causality::Input);
    let c_out = ctl.names(Causality::Output);
    let to_ctl: Vec<String> = c_in
        .iter()
        .filter(|n| !n.starts_with("drv_") && p_out.contains(n))
        .cloned()
        .collect();
    let to_plant: Vec<String> = c_out.iter().filter(|n| p_in.contains(n)).cloned().collect();
    let drv = c_in
        .iter()
        .filter(|n| n.starts_with("drv_"))
        .cloned()
        .collect();
    let diag = c_out
        .iter()
        .filter(|n| n.starts_with("ctl_") || n.starts_with("est_"))
        .cloned();
    let mut truth: Vec<String> = Vec::new();
    for n in PLANT_TRUTH
        .iter()
        .copied()
        .chain(record.iter().map(String::as_str))
    {
        if plant.has(n) && !to_ctl.iter().any(|m| m == n) && !truth.iter().any(|m| m == n) {
            truth.push(n.to_owned());
        }
    }
    let p_names = to_ctl.iter().chain(&truth).cloned().collect();
    let c_names = to_plant.iter().cloned().chain(diag).collect();
    Wiring {
        to_ctl,
        to_plant,
        drv,
        p_names,
        c_names,
    }
}

/// The closed loop of closed_loop.run_closed_loop. An error before the first step (a start
/// value of a variable that does not exist, a failing initialization) is returned as Err; one
/// in a step ends the log at the last communication point and is reported in `Run::error`.
/// With `opts.restore_every`, both FMUs continue in fresh instances restored from their
/// serialized states at every multiple of that time (closed_loop.py's "restore_at").
pub fn run_closed_loop(
    plant_imp: &Fmi2Import,
    ctl_imp: &Fmi2Import,
    sc: &Scenario,
    opts: &Options,
) -> Result<Run, RunError> {
    let mut lp = Loop::new(plant_imp, ctl_imp, sc, opts, LoopNames::default())?;
    let names = lp.names();
    let n_steps = lp.n_steps();
    let restore = lp.restore_period();
    let mut rows = Vec::with_capacity(n_steps + 1);
    rows.push(lp.row(0));
    let mut error = None;
    let started = Instant::now();
    for k in 1..=n_steps {
        let step_once = |lp: &mut Loop| -> Result<(), RunError> {
            if restore.is_some_and(|n| (k - 1) % n == 0 && k > 1) {
                lp.reincarnate(plant_imp, ctl_imp)?;
            }
            lp.step(k)
        };
        if let Err(e) = step_once(&mut lp) {
            error = Some(format!("t = {:.3}: {e}", lp.time(k - 1)));
            break;
        }
        rows.push(lp.row(k));
    }
    let loop_seconds = started.elapsed().as_secs_f64();
    if error.is_none() {
        lp.terminate();
    }
    let steps = rows.len() - 1;
    Ok(Run {
        log: Log { names, rows },
        error,
        loop_seconds,
        steps,
    })
}

/// Instance names of a loop's two FMUs and whether they log (see [`Loop::new`]).
#[derive(Clone, Copy, Debug)]
pub struct LoopNames<'n> {
    pub plant: &'n str,
    pub controller: &'n str,
    /// fmi2SetDebugLogging(true, [`LOGGED_CATEGORIES`]) on every instance (the fresh ones of a
    /// restore too): events and every status category, not the per-call logFmiCalls.
    pub logging: bool,
}

impl Default for LoopNames<'_> {
    fn default() -> Self {
        LoopNames {
            plant: "plant",
            controller: "controller",
            logging: false,
        }
    }
}

/// The log categories a logging loop enables (both FMUs declare them; logFmiCalls, one
/// message per FMI call, is left off).
pub const LOGGED_CATEGORIES: &[&str] = &[
    "logEvents",
    "logStatusWarning",
    "logStatusDiscard",
    "logStatusError",
    "logStatusFatal",
];

/// One closed loop in progress: both slaves, the wiring, the exchange buffers and the values
/// of the last communication point. [`run_closed_loop`] logs one; the soak (`soak.rs`) steps
/// two in lockstep.
pub struct Loop<'a> {
    sc: &'a Scenario,
    step: f64,
    restore_every: Option<f64>,
    no_op_steps: bool,
    pub plant: Slave,
    pub ctl: Slave,
    names: LoopNames<'a>,
    w: Wiring,
    get_p: Getter,
    get_c: Getter,
    set_c: Getter,
    set_p: Getter,
    n_to_ctl: usize,
    n_to_plant: usize,
    drv_series: Vec<Option<(Points<'a>, bool)>>,
    grade: Option<Points<'a>>,
    brake_index: Option<usize>,
    drv_set: Vec<usize>,
    c_buf: Vec<f64>,
    p_buf: Vec<f64>,
    /// the scenario's sensor faults on the controller's inputs (applied from their time on)
    faults: Vec<ActiveFault>,
    /// the driver inputs of the last step (logged with the row after it)
    d: Vec<Option<f64>>,
    /// plant values (`w.p_names`) and controller values (`w.c_names`) now
    pub pv: Vec<f64>,
    pub cv: Vec<f64>,
}

impl<'a> Loop<'a> {
    /// Both FMUs instantiated, started at their defaults and the scenario's start values,
    /// through initialization (the plant first, the controller from its outputs), the values
    /// of t = 0 read.
    pub fn new(
        plant_imp: &Fmi2Import,
        ctl_imp: &Fmi2Import,
        sc: &'a Scenario,
        opts: &Options,
        names: LoopNames<'a>,
    ) -> Result<Loop<'a>, RunError> {
        for name in opts.record.iter() {
            if !plant_imp
                .model_description()
                .get_model_variables()
                .any(|v| &v.name == name)
            {
                return err(format!("record: DctPlant has no variable {name:?}"));
            }
        }
        if let Some(p) = opts.restore_every {
            if !(p > 0.0 && p.is_finite()) || (p / opts.step).round() < 1.0 {
                return err(format!(
                    "restore_every: {p} is not a multiple of the step > 0"
                ));
            }
        }
        // the plant at its defaults (as closed_loop.py starts it), then the scenario's
        // plant_start
        let mut plant = Slave::new(plant_imp, names.plant, &sc.plant_start)?;
        let mut ctl = Slave::new(ctl_imp, names.controller, &sc.controller_start)?;
        if names.logging {
            plant.log_categories()?;
            ctl.log_categories()?;
        }
        let w = wiring(&plant, &ctl, &opts.record);
        for (name, _) in &sc.series {
            if name != "veh_grade" && !w.drv.contains(name) {
                return err(format!("scenario: the controller has no input {name:?}"));
            }
        }
        let (get_p, get_c) = (plant.getter(&w.p_names)?, ctl.getter(&w.c_names)?);
        let drv_series: Vec<Option<(Points, bool)>> = w
            .drv
            .iter()
            .map(|n| sc.series(n).map(|p| (p, HELD.contains(&n.as_str()))))
            .collect();
        // the controller's inputs: the wired plant outputs, then the scenario's driver inputs;
        // the plant's: the wired controller outputs, the brake torque, the grade
        let drv_set: Vec<usize> = (0..w.drv.len())
            .filter(|k| drv_series[*k].is_some())
            .collect();
        let ctl_in: Vec<String> = w
            .to_ctl
            .iter()
            .chain(drv_set.iter().map(|k| &w.drv[*k]))
            .cloned()
            .collect();
        let grade = sc.series("veh_grade");
        let mut plant_in = w.to_plant.clone();
        plant_in.push("veh_brake_torque_cmd".to_owned());
        if grade.is_some() {
            plant_in.push("veh_grade".to_owned());
        }
        let mut faults = Vec::with_capacity(sc.sensor_faults.len());
        for f in &sc.sensor_faults {
            let Some(index) = w.to_ctl.iter().position(|n| n == &f.name) else {
                return err(format!(
                    "sensor_faults: {:?} is no plant output the controller reads",
                    f.name
                ));
            };
            let seed = match f.kind {
                FaultKind::Noise(_, seed) => seed,
                _ => 0,
            };
            faults.push(ActiveFault {
                index,
                t: f.t,
                kind: f.kind,
                held: None,
                rng: seed,
            });
        }
        let set_c = ctl.getter(&ctl_in)?;
        let set_p = plant.getter(&plant_in)?;
        let set_p_extra = plant.getter(&plant_in[w.to_plant.len()..])?;
        let mut lp = Loop {
            sc,
            step: opts.step,
            restore_every: opts.restore_every,
            no_op_steps: opts.no_op_steps,
            plant,
            ctl,
            names,
            n_to_ctl: w.to_ctl.len(),
            n_to_plant: w.to_plant.len(),
            brake_index: w.drv.iter().position(|n| n == "drv_brake"),
            w,
            get_p,
            get_c,
            set_c,
            set_p,
            drv_series,
            grade,
            drv_set,
            c_buf: vec![0.0; ctl_in.len()],
            p_buf: vec![0.0; plant_in.len()],
            faults,
            d: Vec::new(),
            pv: Vec::new(),
            cv: Vec::new(),
        };
        lp.d = lp.driver(0.0);
        lp.fill_p_extra(0.0);
        lp.plant
            .set_values(&set_p_extra, &lp.p_buf[lp.n_to_plant..])?;
        lp.plant
            .inst
            .exit_initialization_mode()
            .map_err(|e| fmi_err(names.plant, "fmi2ExitInitializationMode", e))?;
        lp.pv = lp.plant.get(&lp.get_p)?;
        lp.fill_c();
        lp.ctl.set_values(&lp.set_c, &lp.c_buf)?;
        lp.ctl
            .inst
            .exit_initialization_mode()
            .map_err(|e| fmi_err(names.controller, "fmi2ExitInitializationMode", e))?;
        lp.cv = lp.ctl.get(&lp.get_c)?;
        Ok(lp)
    }

    /// Communication points after t = 0 up to the scenario's duration.
    pub fn n_steps(&self) -> usize {
        (self.sc.duration / self.step).round() as usize
    }

    /// The time of communication point `k`.
    pub fn time(&self, k: usize) -> f64 {
        k as f64 * self.step
    }

    /// Steps between two restores (None: the instances live through the run).
    pub fn restore_period(&self) -> Option<usize> {
        self.restore_every
            .map(|p| ((p / self.step).round() as usize).max(1))
    }

    /// The log's column names: time, the driver inputs, the plant values, the controller's.
    pub fn names(&self) -> Vec<String> {
        let mut names = vec!["time".to_owned()];
        names.extend(self.w.drv.iter().cloned());
        names.extend(self.w.p_names.iter().cloned());
        names.extend(self.w.c_names.iter().cloned());
        names
    }

    /// The log row of communication point `k` (after [`Loop::step`]`(k)`, or 0 after `new`).
    pub fn row(&self, k: usize) -> Vec<f64> {
        let mut r = Vec::with_capacity(1 + self.d.len() + self.pv.len() + self.cv.len());
        r.push(self.time(k));
        r.extend(self.d.iter().map(|x| x.unwrap_or(0.0)));
        r.extend_from_slice(&self.pv);
        r.extend_from_slice(&self.cv);
        r
    }

    /// The names of `pv` and of `cv`.
    pub fn value_names(&self) -> (&[String], &[String]) {
        (&self.w.p_names, &self.w.c_names)
    }

    /// The position of a plant value in `pv` (a wired output or a recorded one).
    pub fn plant_index(&self, name: &str) -> Option<usize> {
        self.w.p_names.iter().position(|n| n == name)
    }

    // driver values at t (None: not in the scenario, not set, logged as 0)
    fn driver(&self, t: f64) -> Vec<Option<f64>> {
        self.drv_series
            .iter()
            .map(|s| s.map(|(pts, held)| series_value(pts, t, held)))
            .collect()
    }

    fn fill_c(&mut self) {
        let n = self.n_to_ctl;
        self.c_buf[..n].copy_from_slice(&self.pv[..n]);
        for (j, k) in self.drv_set.iter().enumerate() {
            self.c_buf[n + j] = self.d[*k].unwrap_or(0.0);
        }
    }

    fn fill_p_extra(&mut self, t: f64) {
        let b = self.brake_index.and_then(|k| self.d[k]).unwrap_or(0.0);
        self.p_buf[self.n_to_plant] = self.sc.brake_torque_max * b;
        if let Some(g) = self.grade {
            self.p_buf[self.n_to_plant + 1] = series_value(g, t, false);
        }
    }

    /// One communication step from point k - 1 to k: both FMUs get the values of point
    /// k - 1 (Jacobi), the controller steps, then the plant, then both are read.
    pub fn step(&mut self, k: usize) -> Result<(), RunError> {
        let (t, step) = (self.time(k - 1), self.step);
        self.d = self.driver(t);
        self.fill_c();
        for f in self.faults.iter_mut() {
            f.apply(t, &mut self.c_buf[f.index]);
        }
        self.ctl.set_values(&self.set_c, &self.c_buf)?;
        let n = self.n_to_plant;
        self.p_buf[..n].copy_from_slice(&self.cv[..n]);
        self.fill_p_extra(t);
        self.plant.set_values(&self.set_p, &self.p_buf)?;
        let (pn, cn) = (self.names.plant, self.names.controller);
        if self.no_op_steps {
            self.ctl
                .inst
                .last_successful_time()
                .map_err(|e| fmi_err(cn, "fmi2GetRealStatus", e))?;
            self.plant
                .inst
                .last_successful_time()
                .map_err(|e| fmi_err(pn, "fmi2GetRealStatus", e))?;
        } else {
            self.ctl
                .inst
                .do_step(t, step, true)
                .map_err(|e| fmi_err(cn, "fmi2DoStep", e))?;
            self.plant
                .inst
                .do_step(t, step, true)
                .map_err(|e| fmi_err(pn, "fmi2DoStep", e))?;
        }
        self.pv = self.plant.get(&self.get_p)?;
        self.cv = self.ctl.get(&self.get_c)?;
        Ok(())
    }

    /// Both FMUs' serialized states (fmi2GetFMUstate into the slave's one kept state, then
    /// fmi2SerializeFMUstate): (plant, controller).
    pub fn serialize(&mut self) -> Result<(Vec<u8>, Vec<u8>), RunError> {
        Ok((self.plant.serialize()?, self.ctl.serialize()?))
    }

    /// Serializes both FMUs' states and continues in fresh instances (fmi2Instantiate, the
    /// same debug logging, fmi2DeSerializeFMUstate, fmi2SetFMUstate), freeing the old ones,
    /// the controller first, as closed_loop.py does. Returns the serialized states.
    pub fn reincarnate(
        &mut self,
        plant_imp: &Fmi2Import,
        ctl_imp: &Fmi2Import,
    ) -> Result<(Vec<u8>, Vec<u8>), RunError> {
        let c = self.ctl.serialize()?;
        self.ctl.reincarnate(ctl_imp, &c, self.names.logging)?;
        let p = self.plant.serialize()?;
        self.plant.reincarnate(plant_imp, &p, self.names.logging)?;
        Ok((p, c))
    }

    /// fmi2Terminate on both (its status is not checked: the run is over).
    pub fn terminate(&mut self) {
        let _ = self.ctl.inst.terminate();
        let _ = self.plant.inst.terminate();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scenario_file_reads_as_closed_loop_reads_it() {
        let text =
            "# comment\ntime,drv_pedal,drv_selector\n0.0, 0.0, 1\n\n1.0, 0.3, 1\n2.5,0.3,0\n";
        let sc = Scenario::from_csv(text, "x.csv").unwrap();
        assert_eq!(sc.duration, 2.5);
        assert_eq!(sc.brake_torque_max, BRAKE_TORQUE_MAX);
        let pedal = sc.series("drv_pedal").unwrap();
        assert_eq!(pedal, &[(0.0, 0.0), (1.0, 0.3), (2.5, 0.3)]);
        // linear between breakpoints, held for the held inputs
        assert!((series_value(pedal, 0.5, false) - 0.15).abs() < 1e-15);
        let sel = sc.series("drv_selector").unwrap();
        assert_eq!(series_value(sel, 2.4, true), 1.0);
        assert_eq!(series_value(sel, 3.0, true), 0.0);
    }

    #[test]
    fn series_values_of_a_repeated_drive_step_at_the_seam() {
        // a drive that ends at 0.3 and starts at 1.0, played twice: two breakpoints at 2.0
        let pts = [
            (0.0, 1.0),
            (1.0, 0.0),
            (2.0, 0.3),
            (2.0, 1.0),
            (3.0, 0.0),
            (4.0, 0.3),
        ];
        assert_eq!(series_value(&pts, -1.0, false), 1.0);
        assert_eq!(series_value(&pts, 0.5, false), 0.5);
        assert!((series_value(&pts, 1.5, false) - 0.15).abs() < 1e-15);
        assert_eq!(series_value(&pts, 2.0, false), 1.0);
        assert_eq!(series_value(&pts, 2.5, false), 0.5);
        assert_eq!(series_value(&pts, 2.5, true), 1.0);
        assert_eq!(series_value(&pts, 9.0, false), 0.3);
    }

    #[test]
    fn bad_scenarios_name_the_line_or_key() {
        let e = Scenario::from_csv("time,drv_pedal\n0,0\n1,x\n", "s.csv").unwrap_err();
        assert!(e.0.contains("s.csv, line 3, column \"drv_pedal\""), "{e}");
        let e = Scenario::from_csv("time,drv_pedal\n1,0\n0.5,0\n", "s.csv").unwrap_err();
        assert!(e.0.contains("line 3: time goes back"), "{e}");
        let e = Scenario::from_csv("time,drv_pedal\n0,0,1\n", "s.csv").unwrap_err();
        assert!(e.0.contains("line 2: 3 cells"), "{e}");
        let v: Value = serde_json::from_str(r#"{"duration": 1, "set_at": []}"#).unwrap();
        let e = Scenario::from_json(&v).unwrap_err();
        assert!(e.0.contains("unsupported key \"set_at\""), "{e}");
        let v: Value = serde_json::from_str(r#"{"drv_pedal": [[1, 0], [0.5, 1]]}"#).unwrap();
        let e = Scenario::from_json(&v).unwrap_err();
        assert!(e.0.contains("drv_pedal: time goes back at [0.5,1]"), "{e}");
        let v: Value = serde_json::from_str(r#"{"drv_pedal": [[0, 1, 2]]}"#).unwrap();
        assert!(Scenario::from_json(&v)
            .unwrap_err()
            .0
            .contains("not a pair"));
    }

    #[test]
    fn sensor_faults_read_from_json_and_act_from_their_time() {
        let v: Value = serde_json::from_str(
            r#"{"sensor_faults": [{"name": "eng_speed", "t": 0.5, "kind": "stuck"},
                {"name": "hyd_p_c1", "t": 0, "kind": "offset", "value": -3.1e5},
                {"name": "oil_T", "t": 1, "kind": "noise", "value": 2, "seed": 7},
                {"name": "dct_w_diff", "t": 1, "kind": "zero"}]}"#,
        )
        .unwrap();
        let sc = Scenario::from_json(&v).unwrap();
        assert_eq!(sc.sensor_faults[0].kind, FaultKind::Stuck);
        assert_eq!(sc.sensor_faults[1].kind, FaultKind::Offset(-3.1e5));
        assert_eq!(sc.sensor_faults[2].kind, FaultKind::Noise(2.0, 7));
        let mut f = ActiveFault {
            index: 0,
            t: 0.5,
            kind: FaultKind::Stuck,
            held: None,
            rng: 0,
        };
        let (mut a, mut b, mut c) = (1.0, 2.0, 3.0);
        f.apply(0.4, &mut a);
        f.apply(0.5, &mut b);
        f.apply(0.6, &mut c);
        assert_eq!((a, b, c), (1.0, 2.0, 2.0));
        // the noise: zero mean, σ as asked (20,000 samples: within 3 %)
        let mut n = ActiveFault {
            kind: FaultKind::Noise(2.0, 7),
            t: 0.0,
            ..f
        };
        let xs: Vec<f64> = (0..20_000)
            .map(|_| {
                let mut x = 10.0;
                n.apply(1.0, &mut x);
                x - 10.0
            })
            .collect();
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        let sd = (xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / xs.len() as f64).sqrt();
        assert!(mean.abs() < 0.05 && (sd - 2.0).abs() < 0.06, "{mean} {sd}");
        let bad: Value = serde_json::from_str(
            r#"{"sensor_faults": [{"name": "eng_speed", "t": 0, "kind": "drift"}]}"#,
        )
        .unwrap();
        assert!(Scenario::from_json(&bad).is_err());
    }

    #[test]
    fn a_json_scenario_carries_start_values_of_both_fmus() {
        let v: Value = serde_json::from_str(
            r#"{"duration": 2, "brake_torque_max": 3000, "drv_brake": [[0, 1], [1, 0]],
                "plant_start": {"init_mode": 1}, "controller_start": {"ctl_fb_enable": 0}}"#,
        )
        .unwrap();
        let sc = Scenario::from_json(&v).unwrap();
        assert_eq!((sc.duration, sc.brake_torque_max), (2.0, 3000.0));
        assert_eq!(sc.plant_start, vec![("init_mode".to_owned(), 1.0)]);
        assert_eq!(sc.controller_start, vec![("ctl_fb_enable".to_owned(), 0.0)]);
        assert_eq!(
            series_value(sc.series("drv_brake").unwrap(), 0.25, false),
            0.75
        );
    }
}
