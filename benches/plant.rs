//! `cargo bench`: native cost of DctPlant per simulated second at a 1 ms communication
//! step, through the `Model` trait (what `fmi2DoStep` runs after its checks).
//! Prints a table; the fmpy-side figures and ratios come from `tools/bench.py`.

use std::time::Instant;

use dct::fmi2::instance::fresh_store;
use dct::fmi2::model::{InstantiateContext, ModelLog, VarStore};
use dct::fmus::plant_vars::{i, r, VARIABLES};

struct Case {
    name: &'static str,
    launch: bool,
    ints: &'static [(usize, i32)],
    reals: &'static [(usize, f64)],
}

fn store(case: &Case) -> VarStore {
    let mut v = fresh_store(&VARIABLES);
    for (k, x) in case.ints {
        v.int[*k] = *x;
    }
    for (k, x) in case.reals {
        v.real[*k] = *x;
    }
    v
}

fn seconds_per_simulated_second(case: &Case, sim_seconds: f64) -> (f64, i32, i32) {
    let mut v = store(case);
    let ctx = InstantiateContext {
        instance_name: "bench",
        resource_dir: None,
    };
    let mut model = dct::fmus::plant::create(&ctx).expect("create");
    let mut log = ModelLog::default();
    model.initialize(&mut v, 0.0, &mut log).expect("initialize");
    let h = 1e-3;
    let n = (sim_seconds / h).round() as usize;
    let t0 = Instant::now();
    for k in 0..n {
        let t = k as f64 * h;
        if case.launch {
            // launch in 1st through the N215 current: a 45 ms fill pulse, then the valve's
            // static characteristic ramped to 10 bar in 1.5 s; throttle at 11 degrees
            v.real[r::eng_throttle_cmd] = 0.2;
            let p_c: f64 = 1.0e6 * (t / 1.5).min(1.0);
            v.real[r::hyd_i_N215] = if t < 0.045 {
                1.0
            } else {
                0.1 + (p_c * 8e-6 + 0.5) / 10.0
            };
        } else {
            // a throttle blip keeps the engine transient during the run
            v.real[r::eng_throttle_cmd] = if (k / 1000) % 2 == 0 { 0.026 } else { 0.12 };
        }
        model
            .do_step(&mut v, k as f64 * h, h, &mut log)
            .expect("step");
    }
    let cost = t0.elapsed().as_secs_f64() / sim_seconds;
    (cost, v.int[i::sol_steps], v.int[i::sol_rejected])
}

fn main() {
    // hyd_level and syn_level are 1 by default (the full plant)
    const REDUCED: [(usize, i32); 2] = [(i::hyd_level, 0), (i::syn_level, 0)];
    let cases = [
        Case {
            name: "full: launch in 1st through currents, implicit",
            launch: true,
            ints: &[(i::init_mode, 1), (i::init_gear, 1)],
            reals: &[],
        },
        Case {
            name: "full: idle, throttle blips, implicit",
            launch: false,
            ints: &[],
            reals: &[],
        },
        Case {
            name: "reduced: launch in 1st through currents, implicit",
            launch: true,
            ints: &[(i::init_mode, 1), (i::init_gear, 1), REDUCED[0], REDUCED[1]],
            reals: &[],
        },
        Case {
            name: "reduced + clutch_level 0: launch, implicit",
            launch: true,
            ints: &[
                (i::init_mode, 1),
                (i::init_gear, 1),
                (i::clutch_level, 0),
                REDUCED[0],
                REDUCED[1],
            ],
            reals: &[],
        },
        Case {
            name: "reduced: idle, throttle blips, implicit",
            launch: false,
            ints: &[REDUCED[0], REDUCED[1]],
            reals: &[],
        },
        Case {
            name: "reduced: coast from 100 km/h + blips, implicit",
            launch: false,
            ints: &[(i::init_mode, 1), (i::init_gear, 0), REDUCED[0], REDUCED[1]],
            reals: &[(r::init_speed, 27.777_777_777_777_78)],
        },
        Case {
            name: "reduced: coast + blips, RK4 h = 0.1 ms (solver 1)",
            launch: false,
            ints: &[
                (i::init_mode, 1),
                (i::init_gear, 0),
                (i::solver, 1),
                REDUCED[0],
                REDUCED[1],
            ],
            reals: &[(r::init_speed, 27.777_777_777_777_78)],
        },
    ];
    println!("DctPlant native cost at a 1 ms communication step (Model trait, release build)");
    println!(
        "{:<58} {:>14} {:>12} {:>10} {:>9}",
        "case", "ms per sim s", "real-time x", "steps", "rejected"
    );
    // `cargo bench --bench plant -- <text>` runs the cases whose name contains <text>
    let filter: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with("--"));
    for case in &cases {
        if filter.as_deref().is_some_and(|f| !case.name.contains(f)) {
            continue;
        }
        let (cost, steps, rej) = seconds_per_simulated_second(case, 10.0);
        println!(
            "{:<58} {:>14.3} {:>12.1} {:>10} {:>9}",
            case.name,
            cost * 1e3,
            1.0 / cost,
            steps,
            rej
        );
    }
}
