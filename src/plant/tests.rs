//! Whole-plant tests through the `Model` trait (no FMI layer): the same closed forms as
//! the Python §10 checks, runnable with `cargo test`.

use super::*;
use crate::fmi2::instance::fresh_store;
use crate::models::plant_vars::VARIABLES;

pub(crate) fn store_with(ints: &[(usize, i32)], reals: &[(usize, f64)], bools: &[(usize, bool)]) -> VarStore {
    let mut v = fresh_store(&VARIABLES);
    for (k, x) in ints {
        v.int[*k] = *x;
    }
    for (k, x) in reals {
        v.real[*k] = *x;
    }
    for (k, x) in bools {
        v.boolean[*k] = *x;
    }
    v
}

pub(crate) fn start(v: &mut VarStore) -> Plant {
    let mut plant = Plant { run: None };
    let mut log = ModelLog::default();
    plant.initialize(v, 0.0, &mut log).expect("initialize");
    plant
}

pub(crate) fn run(plant: &mut Plant, v: &mut VarStore, t0: f64, dur: f64, h: f64) -> f64 {
    let n = (dur / h).round() as usize;
    let mut log = ModelLog::default();
    let mut t = t0;
    for k in 0..n {
        plant.do_step(v, t, h, &mut log).expect("step");
        t = t0 + (k + 1) as f64 * h;
    }
    t
}

#[test]
fn idle_settles_near_750_rpm() {
    let mut v = store_with(
        &[(i::profile, 1), (i::eng_spark_mode, 1)],
        &[(r::eng_spark_reserve, 10.0), (r::eng_throttle_cmd, 1.5f64.to_radians()), (r::eng_T_acc, 3.0)],
        &[],
    );
    let mut p = start(&mut v);
    run(&mut p, &mut v, 0.0, 10.0, 1e-3);
    let rpm = v.real[r::eng_speed_rpm];
    let pm = v.real[r::eng_p_man];
    let tp = v.real[r::hyd_T_pump];
    eprintln!("idle: {rpm} rpm, p_m {pm} Pa, T_pump {tp}, steps {}", v.int[i::sol_steps]);
    assert!((rpm - 750.0).abs() < 0.1 * 750.0);
}

#[test]
fn neutral_coast_down_follows_closed_form() {
    let v0 = 100.0 / 3.6;
    let mut v = store_with(
        &[(i::profile, 1), (i::init_mode, 1), (i::init_gear, 0)],
        &[(r::init_speed, v0)],
        &[],
    );
    let mut p = start(&mut v);
    run(&mut p, &mut v, 0.0, 10.0, 1e-3);
    let cd = vehicle::CoastDown::neutral(&vehicle::VehicleParams::default(), 0.15);
    let v_ref = cd.speed(v0, 10.0);
    let v_sim = v.real[r::veh_v];
    eprintln!("coast: {v_sim} vs {v_ref}, steps {}, events {}", v.int[i::sol_steps], v.int[i::sol_events]);
    assert!((v_sim / v_ref - 1.0).abs() < 5e-3);
}
