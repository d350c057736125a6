//! The Rust closed-loop master of the integration tests: the native runner's library
//! (runner/, `dct_runner`), which loads the packed `dist/DctPlant.fmu` and
//! `dist/DctController.fmu` through the `fmi` crate's FMI 2 importer and runs them wired by
//! equal names with exactly the communication of `tools/closed_loop.py::run_closed_loop`, so the
//! two runs can be compared value for value.

#![allow(dead_code)] // each test binary uses part of it

pub use dct_runner::{Log, Scenario};
use fmi::fmi2::import::Fmi2Import;
use std::path::{Path, PathBuf};

pub fn dist() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("dist")
}

/// Loads a packed FMU through the `fmi` crate (it extracts the archive into a temp dir).
pub fn import(model: &str) -> Fmi2Import {
    let path = dist().join(format!("{model}.fmu"));
    dct_runner::import(&path).unwrap_or_else(|e| panic!("{e} (pack the FMUs first: ./fmu-pack)"))
}

/// The closed loop of closed_loop.run_closed_loop (scenario, `step`); any error fails the test.
pub fn run_closed_loop(plant: &Fmi2Import, ctl: &Fmi2Import, sc: &Scenario, step: f64) -> Log {
    let opts = dct_runner::Options {
        step,
        ..Default::default()
    };
    let run = dct_runner::run_closed_loop(plant, ctl, sc, &opts).unwrap_or_else(|e| panic!("{e}"));
    if let Some(e) = run.error {
        panic!("{e}");
    }
    run.log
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
        ..Default::default()
    }
}
