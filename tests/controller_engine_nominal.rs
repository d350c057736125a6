//! The controller's nominal engine (`controller::engine_model`) against the plant's engine
//! (`plant::engine`): the throttle angle the controller computes for a manifold pressure is
//! the one at which the plant's manifold settles there. (An integration test: the
//! controller's modules may not name the plant, tests/layering.rs.)

use dct::controller::engine_model::EngineModel;
use dct::plant::engine::{steady_manifold_pressure, EngineParams};
use std::f64::consts::PI;

fn rpm(n: f64) -> f64 {
    n * PI / 30.0
}

#[test]
fn the_throttle_angle_holds_its_manifold_pressure_on_the_plants_engine() {
    // the plant's steady manifold at the angle `throttle_for` gives is the one asked for
    // (choked and subsonic), and the torque inverse returns the pressure of the torque
    let e = EngineModel::default();
    let pe = EngineParams::default();
    let alpha_max = 1.449;
    for n in [1500.0, 3000.0, 4500.0, 6000.0] {
        for p_m in [0.3e5, 0.5e5, 0.7e5, 0.9e5] {
            let a = e.throttle_for(p_m, rpm(n), alpha_max);
            assert!(a > 0.0 && a < alpha_max, "{n} rpm {p_m} Pa: {a}");
            let p_ss = steady_manifold_pressure(&pe, a, rpm(n), e.p_amb, e.t_amb);
            assert!((p_ss - p_m).abs() < 30.0, "{n} rpm: {p_ss} vs {p_m}");
            let t = e.torque(p_m, rpm(n), 0.0, 10e5);
            let back = e.p_man_for_torque(t, rpm(n), 10e5, e.p_amb);
            assert!((back - p_m).abs() < 1.0, "{back} vs {p_m}");
        }
        // ambient and above: wide open; a torque over the full-load one: the cap
        assert_eq!(e.throttle_for(e.p_amb, rpm(n), alpha_max), alpha_max);
        assert_eq!(e.p_man_for_torque(1e4, rpm(n), 0.0, 0.9e5), 0.9e5);
    }
}
