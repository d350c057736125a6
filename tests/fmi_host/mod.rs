//! A closed-loop master on the `fmi` crate's FMI 2 importer (the design card's Rust host): it
//! loads the packed `dist/DctPlant.fmu` and `dist/DctController.fmu` and runs them wired by
//! equal names with exactly the communication of `tools/closed_loop.py::run_closed_loop`
//! (controller first, then plant, both from the values of the last communication point;
//! `veh_brake_torque_cmd` = brake_torque_max × drv_brake), so the two runs can be compared
//! value for value.

#![allow(dead_code)] // each test binary uses part of it

use fmi::fmi2::import::Fmi2Import;
use fmi::fmi2::instance::{CoSimulation, Common, InstanceCS};
use fmi::schema::fmi2::{Causality, ScalarVariableElement};
use fmi::traits::FmiImport;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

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
const HELD: &[&str] = &["drv_selector", "drv_tip", "drv_shift_force"];

pub fn dist() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("dist")
}

/// Loads a packed FMU through the `fmi` crate (it extracts the archive into a temp dir).
pub fn import(model: &str) -> Fmi2Import {
    let path = dist().join(format!("{model}.fmu"));
    fmi::import::from_path(&path).unwrap_or_else(|e| {
        panic!(
            "{}: {e:?} (pack the FMUs first: ./fmu-pack)",
            path.display()
        )
    })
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

/// One slave: an instance and its variables by name.
pub struct Slave {
    pub inst: InstanceCS,
    vars: Vec<Var>,
    by_name: HashMap<String, usize>,
}

/// Value references of a list of names grouped by type, with each one's position in the list.
pub struct Getter {
    groups: [(Vec<u32>, Vec<usize>); 3],
    n: usize,
}

impl Slave {
    /// Instantiated, experiment set up at t = 0, `start` values set, in Initialization Mode.
    pub fn new(imp: &Fmi2Import, name: &str, start: &[(&str, f64)]) -> Slave {
        let mut inst = imp.instantiate_cs(name, false, false).expect("instantiate");
        inst.setup_experiment(None, 0.0, None).expect("setup");
        let vars = variables(imp);
        let by_name = vars
            .iter()
            .enumerate()
            .map(|(k, v)| (v.name.clone(), k))
            .collect();
        let mut s = Slave {
            inst,
            vars,
            by_name,
        };
        let start: Vec<(String, f64)> = start.iter().map(|(n, x)| ((*n).to_owned(), *x)).collect();
        s.set(&start);
        s.inst.enter_initialization_mode().expect("enter");
        s
    }

    pub fn var(&self, name: &str) -> &Var {
        let k = self
            .by_name
            .get(name)
            .unwrap_or_else(|| panic!("no variable {name}"));
        &self.vars[*k]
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
    pub fn set(&mut self, values: &[(String, f64)]) {
        let (mut rv, mut rx, mut iv, mut ix, mut bv, mut bx) = (
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
        );
        for (n, x) in values {
            let v = self.var(n);
            match v.ty {
                Ty::Real => {
                    rv.push(v.vr);
                    rx.push(*x);
                }
                Ty::Integer => {
                    iv.push(v.vr);
                    ix.push(x.trunc() as i32);
                }
                Ty::Boolean => {
                    bv.push(v.vr);
                    bx.push(i32::from(*x != 0.0));
                }
            }
        }
        if !rv.is_empty() {
            self.inst.set_real(&rv, &rx).expect("setReal");
        }
        if !iv.is_empty() {
            self.inst.set_integer(&iv, &ix).expect("setInteger");
        }
        if !bv.is_empty() {
            self.inst.set_boolean(&bv, &bx).expect("setBoolean");
        }
    }

    pub fn getter(&self, names: &[String]) -> Getter {
        let mut groups: [(Vec<u32>, Vec<usize>); 3] = Default::default();
        for (k, n) in names.iter().enumerate() {
            let v = self.var(n);
            let g = &mut groups[v.ty as usize];
            g.0.push(v.vr);
            g.1.push(k);
        }
        Getter {
            groups,
            n: names.len(),
        }
    }

    /// The values of a getter's names as f64, in their order (one get call per type).
    pub fn get(&mut self, g: &Getter) -> Vec<f64> {
        let mut out = vec![0.0; g.n];
        let [(rv, rk), (iv, ik), (bv, bk)] = &g.groups;
        if !rv.is_empty() {
            let mut x = vec![0.0; rv.len()];
            self.inst.get_real(rv, &mut x).expect("getReal");
            rk.iter().zip(x).for_each(|(k, x)| out[*k] = x);
        }
        for (vrs, ks, boolean) in [(iv, ik, false), (bv, bk, true)] {
            if vrs.is_empty() {
                continue;
            }
            let mut x = vec![0; vrs.len()];
            if boolean {
                self.inst.get_boolean(vrs, &mut x).expect("getBoolean");
            } else {
                self.inst.get_integer(vrs, &mut x).expect("getInteger");
            }
            ks.iter().zip(x).for_each(|(k, x)| out[*k] = f64::from(x));
        }
        out
    }
}

/// A drive: driver inputs as (time, value) breakpoints, linear between them except the
/// held ones (closed_loop.series_value).
#[derive(Clone, Debug)]
pub struct Scenario {
    pub duration: f64,
    pub brake_torque_max: f64,
    pub series: Vec<(String, Vec<(f64, f64)>)>,
    pub plant_start: Vec<(&'static str, f64)>,
}

pub fn series_value(points: &[(f64, f64)], t: f64, held: bool) -> f64 {
    if t <= points[0].0 {
        return points[0].1;
    }
    for w in points.windows(2) {
        let ((t0, v0), (t1, v1)) = (w[0], w[1]);
        if t < t1 {
            if held || t1 <= t0 {
                return v0;
            }
            let a = (t - t0) / (t1 - t0);
            return v0 * (1.0 - a) + v1 * a;
        }
    }
    points[points.len() - 1].1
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

/// The closed loop of closed_loop.run_closed_loop (scenario, 1 ms step by default).
pub fn run_closed_loop(
    plant_imp: &Fmi2Import,
    ctl_imp: &Fmi2Import,
    sc: &Scenario,
    step: f64,
) -> Log {
    // the plant at its defaults (as closed_loop.py starts it), then the scenario's plant_start
    let mut plant = Slave::new(plant_imp, "plant", &sc.plant_start);
    let mut ctl = Slave::new(ctl_imp, "controller", &[]);
    let p_out = plant.names(Causality::Output);
    let p_in = plant.names(Causality::Input);
    let to_ctl: Vec<String> = ctl
        .names(Causality::Input)
        .into_iter()
        .filter(|n| !n.starts_with("drv_") && p_out.contains(n))
        .collect();
    let to_plant: Vec<String> = ctl
        .names(Causality::Output)
        .into_iter()
        .filter(|n| p_in.contains(n))
        .collect();
    let drv: Vec<String> = ctl
        .names(Causality::Input)
        .into_iter()
        .filter(|n| n.starts_with("drv_"))
        .collect();
    let diag: Vec<String> = ctl
        .names(Causality::Output)
        .into_iter()
        .filter(|n| n.starts_with("ctl_") || n.starts_with("est_"))
        .collect();
    let truth: Vec<String> = PLANT_TRUTH
        .iter()
        .filter(|n| plant.has(n) && !to_ctl.iter().any(|m| m == *n))
        .map(|n| (*n).to_owned())
        .collect();
    let p_names: Vec<String> = to_ctl.iter().chain(&truth).cloned().collect();
    let c_names: Vec<String> = to_plant.iter().chain(&diag).cloned().collect();
    let (get_p, get_c) = (plant.getter(&p_names), ctl.getter(&c_names));

    let driver = |t: f64| -> Vec<(String, f64)> {
        drv.iter()
            .filter_map(|n| {
                sc.series
                    .iter()
                    .find(|(m, _)| m == n)
                    .map(|(_, pts)| (n.clone(), series_value(pts, t, HELD.contains(&n.as_str()))))
            })
            .collect()
    };
    let brake = |d: &[(String, f64)]| {
        let b = d
            .iter()
            .find(|(n, _)| n == "drv_brake")
            .map_or(0.0, |x| x.1);
        vec![("veh_brake_torque_cmd".to_owned(), sc.brake_torque_max * b)]
    };
    let zip = |names: &[String], vals: &[f64]| -> Vec<(String, f64)> {
        names.iter().cloned().zip(vals.iter().copied()).collect()
    };

    let d0 = driver(0.0);
    plant.set(&brake(&d0));
    plant.inst.exit_initialization_mode().expect("plant exit");
    let mut pv = plant.get(&get_p);
    let mut init = zip(&to_ctl, &pv[..to_ctl.len()]);
    init.extend(d0.iter().cloned());
    ctl.set(&init);
    ctl.inst
        .exit_initialization_mode()
        .expect("controller exit");
    let mut cv = ctl.get(&get_c);

    let mut names = vec!["time".to_owned()];
    names.extend(drv.iter().cloned());
    names.extend(p_names.iter().cloned());
    names.extend(c_names.iter().cloned());
    let row = |t: f64, d: &[(String, f64)], pv: &[f64], cv: &[f64]| {
        let mut r = vec![t];
        for n in &drv {
            r.push(d.iter().find(|(m, _)| m == n).map_or(0.0, |x| x.1));
        }
        r.extend_from_slice(pv);
        r.extend_from_slice(cv);
        r
    };
    let n_steps = (sc.duration / step).round() as usize;
    let mut rows = Vec::with_capacity(n_steps + 1);
    rows.push(row(0.0, &d0, &pv, &cv));
    for k in 1..=n_steps {
        let t = (k - 1) as f64 * step;
        let d = driver(t);
        let mut sensed = zip(&to_ctl, &pv[..to_ctl.len()]);
        sensed.extend(d.iter().cloned());
        ctl.set(&sensed);
        let mut cmd = zip(&to_plant, &cv[..to_plant.len()]);
        cmd.extend(brake(&d));
        plant.set(&cmd);
        ctl.inst.do_step(t, step, true).expect("controller doStep");
        plant.inst.do_step(t, step, true).expect("plant doStep");
        pv = plant.get(&get_p);
        cv = ctl.get(&get_c);
        rows.push(row(k as f64 * step, &d, &pv, &cv));
    }
    Log { names, rows }
}

/// The first 10 s of closed_loop.DRIVE_CYCLE: launch at 30 % pedal, upshifts, kickdown at 9 s.
pub fn drive_cycle_10s() -> Scenario {
    Scenario {
        duration: 10.0,
        brake_torque_max: 3000.0,
        series: vec![
            ("drv_selector".into(), vec![(0.0, 1.0)]),
            (
                "drv_brake".into(),
                vec![(0.0, 1.0), (0.9, 1.0), (1.0, 0.0), (20.0, 0.0), (20.5, 0.4)],
            ),
            (
                "drv_pedal".into(),
                vec![
                    (0.0, 0.0),
                    (1.0, 0.0),
                    (1.001, 0.3),
                    (9.0, 0.3),
                    (9.001, 1.0),
                    (12.0, 1.0),
                    (12.001, 0.0),
                ],
            ),
        ],
        plant_start: vec![],
    }
}
