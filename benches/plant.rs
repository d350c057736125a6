//! `cargo bench`: native cost of DctPlant per simulated second at a 1 ms communication
//! step, through the `Model` trait (what `fmi2DoStep` runs after its checks).
//! Prints a table; the fmpy-side figures and ratios come from `tools/bench.py`.

use std::time::Instant;

use dct::fmi2::instance::fresh_store;
use dct::fmi2::model::{Model, ModelLog, VarStore};
use dct::fmus::plant::Plant;
use dct::fmus::plant_vars::{i, r, VARIABLES};
use dct::solver::Stats;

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

/// Cost per simulated second, the distribution of one step's wall time (median, p99.9,
/// max [µs]) and the solver's counters over the run.
struct Run {
    cost: f64,
    step_time: [f64; 3],
    steps: u64,
    stats: Stats,
}

fn seconds_per_simulated_second(case: &Case, sim_seconds: f64) -> Run {
    let mut v = store(case);
    let mut model = Plant::new();
    let mut log = ModelLog::default();
    model.initialize(&mut v, 0.0, &mut log).expect("initialize");
    let h = 1e-3;
    let n = (sim_seconds / h).round() as usize;
    // wall time of each do_step [µs] (one fmi2DoStep after the FMI layer's checks)
    let mut step_us = Vec::with_capacity(n);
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
        let t_step = Instant::now();
        model
            .do_step(&mut v, k as f64 * h, h, &mut log)
            .expect("step");
        step_us.push(t_step.elapsed().as_secs_f64() * 1e6);
    }
    let cost = t0.elapsed().as_secs_f64() / sim_seconds;
    step_us.sort_by(f64::total_cmp);
    let quantile = |q: f64| step_us[((step_us.len() - 1) as f64 * q).round() as usize];
    let step_time = [quantile(0.5), quantile(0.999), quantile(1.0)];
    let stats = model.solver_stats().expect("initialised");
    // BENCH_FINGERPRINT=1: a hash of every real variable's bits at the end, to tell a
    // bit-identical trajectory from a changed one between two builds
    if std::env::var_os("BENCH_FINGERPRINT").is_some() {
        let h = v.real.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, x| {
            (h ^ x.to_bits()).wrapping_mul(0x0100_0000_01b3)
        });
        eprintln!("fingerprint {:016x}  {}", h, case.name);
    }
    Run {
        cost,
        step_time,
        steps: n as u64,
        stats,
    }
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
        "{:<58} {:>12} {:>11} {:>25} {:>8} {:>8} {:>7} {:>9} {:>8} {:>8} {:>8}",
        "case",
        "ms per sim s",
        "real-time x",
        "step us: median/p99.9/max",
        "steps",
        "rejected",
        "events",
        "rhs/step",
        "jac/step",
        "lu/step",
        "g/step"
    );
    // simulated seconds per case (BENCH_SECONDS, default 10; shorter under valgrind)
    let sim_seconds = std::env::var("BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse::<f64>().ok())
        .filter(|s| *s > 0.0)
        .unwrap_or(10.0);
    // `cargo bench --bench plant -- <text>` runs the cases whose name contains <text>
    let filter: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with("--"));
    for case in &cases {
        if filter.as_deref().is_some_and(|f| !case.name.contains(f)) {
            continue;
        }
        let run = seconds_per_simulated_second(case, sim_seconds);
        let st = &run.stats;
        let per_step = |n: u64| n as f64 / run.steps as f64;
        println!(
            "{:<58} {:>12.3} {:>11.1} {:>25} {:>8} {:>8} {:>7} {:>9.2} {:>8.3} {:>8.3} {:>8.2}",
            case.name,
            run.cost * 1e3,
            1.0 / run.cost,
            format!(
                "{:.1}/{:.1}/{:.1}",
                run.step_time[0], run.step_time[1], run.step_time[2]
            ),
            st.accepted_steps,
            st.rejected_steps,
            st.events,
            per_step(st.rhs_evals),
            per_step(st.jac_evals),
            per_step(st.lu_factorizations),
            per_step(st.event_fn_evals)
        );
    }
}
