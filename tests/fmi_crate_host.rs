//! The `fmi` crate family as the Rust host (issue 18 item 7):
//! - `fmi` 0.8's FMI 2 importer loads both packed FMUs and runs the equal-name closed loop for
//!   10 s (the first 10 s of closed_loop.DRIVE_CYCLE: launch, upshifts, kickdown); every logged
//!   signal matches the same run through fmpy (tools/closed_loop.py, in the project's .venv)
//!   to 1e-9 relative;
//! - `fmi-schema` reads both generated modelDescription.xml back into its typed model, and
//!   every variable's attributes it knows (name, value reference, description, causality,
//!   variability, initial, type, start) equal the variable table compiled into the library;
//!   the InitialUnknowns it reads carry the dependencies of item 1.

mod fmi_host;

use dct::fmi2::model::ModelInfo;
use dct::fmi2::vars::{self, Start, VarType};
use dct::fmus::{CONTROLLER, PLANT};
use fmi::schema::fmi2::{self as schema, ScalarVariableElement};
use fmi::traits::FmiImport;
use std::path::Path;
use std::process::Command;
use std::str::FromStr;

const FMPY_REFERENCE: &str = r#"
import sys
sys.path.insert(0, "tools")
import numpy as np
from closed_loop import run_closed_loop, DRIVE_CYCLE
log = run_closed_loop("dist/DctPlant.fmu", "dist/DctController.fmu", {**DRIVE_CYCLE, "duration": 10.0})
assert log["_error"] is None, log["_error"]
names = [n for n in log if not n.startswith("_")]
np.savetxt(sys.argv[1], np.column_stack([log[n] for n in names]), fmt="%.17g", delimiter=",",
           header=",".join(names), comments="")
"#;

fn fmpy_reference(out: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = root.join(".venv/bin/python");
    assert!(
        python.is_file(),
        "{} missing: the fmpy reference run needs the project's venv (tools/setup-venv)",
        python.display()
    );
    let p = Command::new(&python)
        .current_dir(root)
        .env("OPENBLAS_NUM_THREADS", "1")
        .args(["-c", FMPY_REFERENCE])
        .arg(out)
        .output()
        .expect("run python");
    assert!(
        p.status.success(),
        "fmpy reference run failed:\n{}",
        String::from_utf8_lossy(&p.stderr)
    );
    let text = std::fs::read_to_string(out).unwrap();
    let mut lines = text.lines();
    let names = lines
        .next()
        .unwrap()
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(|x| x.parse::<f64>().unwrap()).collect())
        .collect();
    (names, rows)
}

#[test]
fn closed_loop_through_the_fmi_crate_matches_fmpy() {
    let plant = fmi_host::import("DctPlant");
    let ctl = fmi_host::import("DctController");
    let log = fmi_host::run_closed_loop(&plant, &ctl, &fmi_host::drive_cycle_10s(), 1e-3);
    assert_eq!(log.rows.len(), 10_001);
    let tmp = std::env::temp_dir().join(format!("fmpy_ref_{}.csv", std::process::id()));
    let (names, rows) = fmpy_reference(&tmp);
    let _ = std::fs::remove_file(&tmp);
    assert_eq!(rows.len(), log.rows.len(), "number of communication points");
    assert_eq!(names, log.names, "the two masters log the same signals");
    let mut worst = (0.0f64, String::new());
    for (j, name) in names.iter().enumerate() {
        for (k, (a, b)) in log.rows.iter().zip(&rows).enumerate() {
            let (x, y) = (a[j], b[j]);
            let err = (x - y).abs() / y.abs().max(1.0);
            assert!(
                err <= 1e-9 || (x.is_nan() && y.is_nan()),
                "{name} at t = {}: fmi crate {x:e}, fmpy {y:e}",
                k as f64 * 1e-3
            );
            if err > worst.0 {
                worst = (err, name.clone());
            }
        }
    }
    // the drive really happened: launched, shifted, the kickdown
    let v = log.column("veh_v").unwrap();
    let gear = log.column("ctl_gear_cur").unwrap();
    assert!(v[10_000] > 5.0, "vehicle at {} m/s after 10 s", v[10_000]);
    assert!(gear.iter().any(|g| *g >= 2.0), "no upshift in 10 s");
    eprintln!(
        "fmi crate vs fmpy: {} signals x {} points, largest relative difference {:e} ({})",
        names.len(),
        rows.len(),
        worst.0,
        worst.1
    );
}

fn start_of(elem: &ScalarVariableElement) -> Start {
    match elem {
        ScalarVariableElement::Real(r) => r.start.map_or(Start::None, Start::Real),
        ScalarVariableElement::Integer(i) => i.start.map_or(Start::None, Start::Integer),
        ScalarVariableElement::Boolean(b) => b.start.map_or(Start::None, Start::Boolean),
        _ => Start::None,
    }
}

fn check_schema(info: &ModelInfo) {
    let md =
        schema::Fmi2ModelDescription::from_str(info.model_description_xml).unwrap_or_else(|e| {
            panic!(
                "{}: fmi-schema cannot read it: {e:?}",
                info.model_identifier
            )
        });
    // the packed FMU carries the same text
    let packed = fmi_host::import(info.model_identifier);
    assert_eq!(packed.model_description().guid, info.guid);
    assert_eq!(md.guid, info.guid);
    assert_eq!(md.model_name, info.model_identifier);
    let cs = md.co_simulation.as_ref().expect("CoSimulation element");
    assert_eq!(cs.model_identifier, info.model_identifier);
    let svs: Vec<&schema::ScalarVariable> = md.get_model_variables().collect();
    assert_eq!(svs.len(), info.variables.len(), "number of variables");
    for (sv, def) in svs.iter().zip(info.variables) {
        let what = format!("{} {}", info.model_identifier, def.name);
        assert_eq!(sv.name, def.name, "{what}: order");
        assert_eq!(
            sv.value_reference, def.value_reference,
            "{what}: valueReference"
        );
        assert!(
            sv.description.as_deref().is_some_and(|d| !d.is_empty()),
            "{what}: description"
        );
        let caus = match def.causality {
            vars::Causality::Independent => schema::Causality::Independent,
            vars::Causality::Parameter => schema::Causality::Parameter,
            vars::Causality::CalculatedParameter => schema::Causality::CalculatedParameter,
            vars::Causality::Input => schema::Causality::Input,
            vars::Causality::Output => schema::Causality::Output,
            vars::Causality::Local => schema::Causality::Local,
        };
        assert_eq!(sv.causality, caus, "{what}: causality");
        let vari = match def.variability {
            vars::Variability::Constant => schema::Variability::Constant,
            vars::Variability::Fixed => schema::Variability::Fixed,
            vars::Variability::Tunable => schema::Variability::Tunable,
            vars::Variability::Discrete => schema::Variability::Discrete,
            vars::Variability::Continuous => schema::Variability::Continuous,
        };
        assert_eq!(
            sv.variability.unwrap_or_default(),
            vari,
            "{what}: variability"
        );
        // `initial` is written only where it is not the default; compare the effective one
        let init = match (&sv.initial, def.initial) {
            (Some(schema::Initial::Exact), vars::Initial::Exact)
            | (Some(schema::Initial::Approx), vars::Initial::Approx)
            | (Some(schema::Initial::Calculated), vars::Initial::Calculated) => true,
            (None, i) => i == default_initial(def),
            _ => false,
        };
        assert!(
            init,
            "{what}: initial {:?} vs table {:?}",
            sv.initial, def.initial
        );
        let ty = match sv.elem {
            ScalarVariableElement::Real(_) => VarType::Real,
            ScalarVariableElement::Integer(_) => VarType::Integer,
            ScalarVariableElement::Boolean(_) => VarType::Boolean,
            _ => panic!("{what}: String/Enumeration"),
        };
        assert_eq!(ty, def.ty, "{what}: type");
        let start = start_of(&sv.elem);
        match (start, def.start) {
            (Start::Real(a), Start::Real(b)) => {
                assert_eq!(a.to_bits(), b.to_bits(), "{what}: start")
            }
            (a, b) => assert_eq!(a, b, "{what}: start"),
        }
    }
    // InitialUnknowns: every one carries dependencies (item 1), none is an input itself
    let iu = &md.model_structure.initial_unknowns.unknowns;
    assert!(!iu.is_empty());
    for u in iu {
        assert!(
            !u.dependencies.is_empty(),
            "{}: index {} without dependencies",
            info.model_identifier,
            u.index
        );
        let def = &info.variables[u.index as usize - 1];
        assert_eq!(
            def.causality,
            vars::Causality::Output,
            "{}: InitialUnknown {}",
            info.model_identifier,
            def.name
        );
    }
}

/// FMI 2.0 table of the default `initial` per (causality, variability).
fn default_initial(def: &vars::VarDef) -> vars::Initial {
    use vars::{Causality as C, Initial as I, Variability as V};
    match (def.causality, def.variability) {
        (C::Independent | C::Input, _) => I::None,
        (C::Parameter, _) | (_, V::Constant) => I::Exact,
        _ => I::Calculated,
    }
}

#[test]
fn fmi_schema_reads_the_generated_model_descriptions() {
    check_schema(&PLANT);
    check_schema(&CONTROLLER);
}

#[test]
fn soak_restores_both_fmus_into_fresh_instances_bit_exactly() {
    // the soak of runner/src/soak.rs on the 10 s drive (launch, upshifts, kickdown), both
    // FMUs restored from their serialized states every 2.5 s, against the uninterrupted pair
    let plant = fmi_host::import("DctPlant");
    let ctl = fmi_host::import("DctController");
    let so = dct_runner::soak::SoakOptions {
        restore_every: 2.5,
        cycle: 5.0,
    };
    let mut cycles = Vec::new();
    let summary = dct_runner::soak::soak(
        &plant,
        &ctl,
        &fmi_host::drive_cycle_10s(),
        &dct_runner::Options::default(),
        &so,
        |c| cycles.push(c.clone()),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    let s = &summary["summary"];
    assert_eq!(s["ok"], true, "{}", s["error"]);
    assert_eq!(cycles.len(), 2);
    assert_eq!(s["cycles"], 2);
    assert_eq!(s["restores"], 3, "at 2.5, 5 and 7.5 s");
    assert_eq!(
        s["n_diff_values"], 0,
        "first difference {}",
        s["first_diff"]
    );
    assert_eq!(s["roundtrip_mismatches"], 0);
    // every output of both FMUs is compared: the plant's 147 and the controller's
    assert!(s["compared_per_step"].as_u64().unwrap() > 200);
    let rel = s["residual_max_rel"].as_f64().unwrap();
    assert!(rel.abs() < 1e-3, "energy residual {rel:e} of the supplied");
    assert!(s["supplied_J"].as_f64().unwrap() > 1e5);
}
