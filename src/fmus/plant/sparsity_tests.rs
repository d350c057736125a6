//! The plant's declared Jacobian sparsity (`PlantSystem::structure`) against dense finite
//! differences: along launches, preselections with the synchronizer, a coast with
//! throttle blips, a stall, brakes holding on a grade and a tie-up, on both hydraulic
//! levels, every derivative whose value moves when one state is perturbed (by the solver's
//! perturbation and by ±0.1 % of the state's scale) must declare that state. A read left out
//! of the declarations fails here (the solver's grouped Jacobian would then mix columns).

use super::tests::{start, store_with};
use super::*;
use crate::solver::OdeSystem;

/// Declared entries and those seen to move, over the active (differenced) columns.
#[derive(Default)]
struct Coverage {
    declared: std::collections::BTreeSet<(usize, usize)>,
    seen: std::collections::BTreeSet<(usize, usize)>,
    points: usize,
}

/// Checks the pattern at the plant's current state and modes.
fn check_point(plant: &Plant, v: &VarStore, what: &str, t: f64, cov: &mut Coverage) {
    let run = plant.run.as_ref().expect("initialised");
    let p = PlantParams::from_store(v).expect("params");
    let u = read_inputs(v, run.t_clutch_prev);
    let mut sys = PlantSystem::new(&p, &u, &plant.tables, run.modes);
    let rows = sys.structure();
    let atol = system::absolute_tolerances(&p);
    let mut f0 = [0.0; sx::N];
    sys.rhs_probe(0.0, &run.x, &mut f0);
    let mut f = [0.0; sx::N];
    let mut y = run.x.clone();
    let differenced: Vec<usize> = (0..sx::N).filter(|&j| !sys.is_quadrature(j)).collect();
    for j in differenced {
        let scale = run.x[j].abs().max(atol[j] / p.rtol);
        let xj = run.x[j];
        for (i, row) in rows.iter().enumerate() {
            if row.contains(j) {
                cov.declared.insert((i, j));
            }
        }
        for xp in [
            xj + f64::EPSILON.sqrt() * scale,
            xj + 1e-3 * scale,
            xj - 1e-3 * scale,
        ] {
            y[j] = xp;
            sys.rhs_probe(0.0, &y, &mut f);
            for i in 0..sx::N {
                if f[i].to_bits() != f0[i].to_bits() {
                    assert!(
                        rows[i].contains(j),
                        "{what}, t = {t}: d{i}/dt moves with state {j} (modes {:?}) but its \
                         declaration {:?} leaves it out",
                        run.modes,
                        rows[i].iter().collect::<Vec<_>>()
                    );
                    cov.seen.insert((i, j));
                }
            }
        }
        y[j] = xj;
    }
    cov.points += 1;
}

/// Runs `dur` seconds at 1 ms with `inputs(t, store)` before each step, checking every
/// `every`-th communication point.
fn along(
    what: &str,
    v: &mut VarStore,
    dur: f64,
    every: usize,
    cov: &mut Coverage,
    inputs: impl Fn(f64, &mut VarStore),
) {
    let mut plant = start(v);
    let mut log = ModelLog::default();
    let h = 1e-3;
    for k in 0..(dur / h).round() as usize {
        let t = k as f64 * h;
        inputs(t, v);
        plant.do_step(v, t, h, &mut log).expect("step");
        if k % every == 0 {
            check_point(&plant, v, what, t + h, cov);
        }
    }
}

/// The bench's launch: a 45 ms N215 fill pulse, then the valve characteristic ramped to 10
/// bar in 1.5 s, 11 degrees throttle.
fn launch_inputs(t: f64, v: &mut VarStore) {
    v.real[r::eng_throttle_cmd] = 0.2;
    let p_c: f64 = 1.0e6 * (t / 1.5).min(1.0);
    v.real[r::hyd_i_N215] = if t < 0.045 {
        1.0
    } else {
        0.1 + (p_c * 8e-6 + 0.5) / 10.0
    };
}

#[test]
fn declared_sparsity_holds_every_read_along_launches_shifts_coasts_and_stops() {
    let mut cov = Coverage::default();
    for level in [0, 1] {
        let lv = [(i::hyd_level, level), (i::syn_level, level)];
        for extra in [
            vec![],
            vec![(i::clutch_level, 0)],
            vec![(i::vehicle_level, 0), (i::eng_spark_mode, 1)],
            vec![(i::eng_model, 1)],
        ] {
            let mut ints = vec![(i::init_mode, 1), (i::init_gear, 1)];
            ints.extend_from_slice(&lv);
            ints.extend(extra.iter().copied());
            let mut v = store_with(&ints, &[], &[]);
            let what = format!("launch {ints:?}");
            along(&what, &mut v, 2.0, 20, &mut cov, launch_inputs);
        }
        // driving in 1st with K1 closed; N90 then pushes SF24 into 2nd (synchronizer, dog)
        let w0 = 3000.0 * std::f64::consts::PI / 30.0;
        let mut v = store_with(
            &[lv[0], lv[1], (i::init_mode, 1), (i::init_gear, 1)],
            &[
                (r::init_speed, w0 / (3.462 * 4.058) * 0.31),
                (r::hyd_i_N215, 1.0),
                (r::eng_throttle_cmd, 0.2),
            ],
            &[],
        );
        along("preselection of 2nd", &mut v, 1.0, 5, &mut cov, |t, v| {
            v.boolean[b::hyd_u_N90] = t >= 0.3;
        });
        // coast from 100 km/h in neutral with throttle blips, then braking to rest
        let mut v = store_with(
            &[lv[0], lv[1], (i::init_mode, 1), (i::init_gear, 0)],
            &[(r::init_speed, 100.0 / 3.6)],
            &[],
        );
        along("coast and stop", &mut v, 4.0, 25, &mut cov, |t, v| {
            v.real[r::eng_throttle_cmd] = if (t * 2.0) as i64 % 2 == 0 {
                0.026
            } else {
                0.12
            };
            v.real[r::veh_brake_torque_cmd] = if t > 1.0 { 8000.0 } else { 0.0 };
        });
        // brakes holding on a grade; the engine stalls on a fuel cut
        let mut v = store_with(
            &[lv[0], lv[1], (i::profile, 1)],
            &[
                (r::veh_grade, 0.1f64.atan()),
                (r::veh_brake_torque_cmd, 2000.0),
            ],
            &[],
        );
        along(
            "hold on a grade, stall",
            &mut v,
            3.0,
            25,
            &mut cov,
            |t, v| {
                v.boolean[b::eng_fuel_cut] = t > 0.5;
            },
        );
        // tie-up: 1st and 5th engaged at once by the forks' direct forces (reduced gear
        // actuation), then K1 closes
        let mut v = store_with(
            &[lv[0], (i::syn_level, 0), (i::syn_cmd_mode, 1)],
            &[(r::syn_F_cmd_SF13, 450.0), (r::syn_F_cmd_SF5N, 450.0)],
            &[],
        );
        along("tie-up", &mut v, 1.0, 20, &mut cov, |t, v| {
            if t > 0.3 {
                v.real[r::hyd_i_N215] = 1.0;
                v.real[r::eng_throttle_cmd] = 0.3;
            }
        });
    }
    let (declared, seen) = (cov.declared.len(), cov.seen.len());
    eprintln!(
        "{} points: {seen} of the {declared} declared entries seen to move",
        cov.points
    );
    // the declarations are supersets, but not blankets: most of them are real reads
    assert!(seen * 10 >= declared * 6, "{seen} of {declared}");
}
