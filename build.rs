//! Generates, for every model described in `modelDescription/*.json` (all JSON files except
//! `units.json`), the Rust variable table `OUT_DIR/<modelIdentifier>_vars.rs` and the
//! modelDescription.xml embedded in it (`OUT_DIR/<modelIdentifier>.xml` is a copy for
//! inspection). The generator itself lives in `src/fmi2/codegen.rs` so that it is unit-tested.
//! Besides `<Model>.vars` each model has `<Model>.initdeps`, the inputs its outputs depend on
//! in Initialization Mode (measured by `tests_py/initdeps.py`), for `<InitialUnknowns>`.
//!
//! `generationDateAndTime` comes from `SOURCE_DATE_EPOCH` when set, else it is the fixed
//! `2026-01-01T00:00:00Z` (reproducible builds, PKG-07). The GUID does not depend on it.
//!
//! Feature `panic-trigger` (test-only): appends to DctPlant the tunable Integer parameter
//! `dbg_panic_trigger` (vr 99999); the plant panics in doStep when it equals 42, which
//! exercises the FMI layer's panic containment (ABI-03). The GUID changes with it.

#[path = "src/fmi2/codegen.rs"]
#[allow(dead_code)]
mod codegen;

use std::fs;
use std::path::{Path, PathBuf};

const DEFAULT_DATE: &str = "2026-01-01T00:00:00Z";

const PANIC_TRIGGER_ROW: &str = "99999 | dbg_panic_trigger | Integer | parameter | tunable | exact | | | 0 | | | Test-only (cargo feature panic-trigger, never in a release FMU): fmi2DoStep panics when this equals 42, to test panic containment";

fn read(path: &Path) -> String {
    fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()))
}

fn main() {
    let manifest = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR"));
    let out_dir = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR"));
    let md_dir = manifest.join("modelDescription");
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=src/fmi2/codegen.rs");
    println!("cargo:rerun-if-changed=modelDescription");
    println!("cargo:rerun-if-env-changed=SOURCE_DATE_EPOCH");

    let date = match std::env::var("SOURCE_DATE_EPOCH") {
        Ok(s) if !s.trim().is_empty() => {
            let epoch: i64 = s
                .trim()
                .parse()
                .unwrap_or_else(|_| panic!("SOURCE_DATE_EPOCH={s:?} is not an integer"));
            codegen::format_utc(epoch)
        }
        _ => DEFAULT_DATE.to_owned(),
    };
    let version = std::env::var("CARGO_PKG_VERSION").unwrap_or_default();
    let license = std::env::var("CARGO_PKG_LICENSE").unwrap_or_default();
    let panic_trigger = std::env::var_os("CARGO_FEATURE_PANIC_TRIGGER").is_some();

    let units_path = md_dir.join("units.json");
    let units = read(&units_path);

    let mut jsons: Vec<PathBuf> = fs::read_dir(&md_dir)
        .unwrap_or_else(|e| panic!("cannot list {}: {e}", md_dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| x == "json")
                && p.file_name().is_some_and(|n| n != "units.json")
        })
        .collect();
    jsons.sort();
    assert!(!jsons.is_empty(), "no model json in {}", md_dir.display());

    let mut seen: Vec<(String, String)> = Vec::new();
    for json_path in &jsons {
        let model_json = read(json_path);
        let header = codegen::parse_header(&model_json)
            .unwrap_or_else(|e| panic!("{}: {e}", json_path.display()));
        let vars_path = md_dir.join(&header.variables_file);
        let vars = read(&vars_path);
        // MD-13: the measured initialization dependencies (tests_py/initdeps.py)
        let initdeps_path = vars_path.with_extension("initdeps");
        let initdeps = read(&initdeps_path);
        let extra = if panic_trigger && header.model_identifier == "DctPlant" {
            PANIC_TRIGGER_ROW
        } else {
            ""
        };
        let g = codegen::generate(&codegen::Inputs {
            model_json: &model_json,
            vars_text: &vars,
            extra_vars_text: extra,
            initdeps_text: &initdeps,
            units_json: &units,
            version: &version,
            license: &license,
            date_time: &date,
        })
        .unwrap_or_else(|e| panic!("modelDescription/{}: {e}", header.variables_file));
        for (id, guid) in &seen {
            assert!(
                *id != g.model_identifier,
                "two models with modelIdentifier {id}"
            );
            assert!(
                *guid != g.guid,
                "models {id} and {} share a GUID",
                g.model_identifier
            );
        }
        seen.push((g.model_identifier.clone(), g.guid.clone()));
        let rs = out_dir.join(format!("{}_vars.rs", g.model_identifier));
        fs::write(&rs, &g.rust).unwrap_or_else(|e| panic!("cannot write {}: {e}", rs.display()));
        let xml = out_dir.join(format!("{}.xml", g.model_identifier));
        fs::write(&xml, &g.xml).unwrap_or_else(|e| panic!("cannot write {}: {e}", xml.display()));
    }
}
