//! Whole-plant tests through the `Model` trait (no FMI layer): the same closed forms as
//! the Python §10 checks, runnable with `cargo test`.

use super::*;
use crate::fmi2::instance::fresh_store;
use crate::fmus::plant_vars::VARIABLES;

/// A variable store with the defaults and these values. The mechanics tests below were
/// written for the reduced actuation: `hyd_level` and `syn_level` are 0 unless `ints` sets
/// them.
pub(crate) fn store_with(
    ints: &[(usize, i32)],
    reals: &[(usize, f64)],
    bools: &[(usize, bool)],
) -> VarStore {
    let mut v = fresh_store(&VARIABLES);
    v.int[i::hyd_level] = 0;
    v.int[i::syn_level] = 0;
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
    let mut plant = Plant::new();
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
        &[
            (r::eng_spark_reserve, 10.0),
            (r::eng_throttle_cmd, 1.5f64.to_radians()),
            (r::eng_T_acc, 3.0),
        ],
        &[],
    );
    let mut p = start(&mut v);
    run(&mut p, &mut v, 0.0, 10.0, 1e-3);
    let rpm = v.real[r::eng_speed_rpm];
    let pm = v.real[r::eng_p_man];
    let tp = v.real[r::hyd_T_pump];
    eprintln!(
        "idle: {rpm} rpm, p_m {pm} Pa, T_pump {tp}, steps {}",
        v.int[i::sol_steps]
    );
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
    eprintln!(
        "coast: {v_sim} vs {v_ref}, steps {}, events {}",
        v.int[i::sol_steps],
        v.int[i::sol_events]
    );
    assert!((v_sim / v_ref - 1.0).abs() < 5e-3);
}

/// §10 #22: engine work minus pump work, the sum of all losses, and the residual
/// `supplied − ΔE_stored − losses` since the stored energy was `e0`.
fn energy_balance(v: &VarStore, e0: f64) -> (f64, f64, f64) {
    let losses: f64 = [
        r::E_aero,
        r::E_roll,
        r::E_tyre_slip,
        r::E_hs_damp,
        r::E_brake,
        r::E_grade,
        r::E_mesh_spin,
        r::E_clutch1,
        r::E_clutch2,
        r::E_sync,
    ]
    .iter()
    .map(|k| v.real[*k])
    .sum();
    let supplied = v.real[r::E_eng_out] - v.real[r::E_pump];
    (
        supplied,
        losses,
        supplied - (v.real[r::E_mech_stored] - e0) - losses,
    )
}

fn coast_store(extra_ints: &[(usize, i32)]) -> VarStore {
    let mut ints = vec![(i::profile, 1), (i::init_mode, 1), (i::init_gear, 0)];
    ints.extend_from_slice(extra_ints);
    store_with(&ints, &[(r::init_speed, 100.0 / 3.6)], &[])
}

#[test]
fn rigid_vehicle_and_rk4_reproduce_the_coast_down() {
    let cd = vehicle::CoastDown::neutral(&vehicle::VehicleParams::default(), 0.15);
    let v0 = 100.0 / 3.6;
    for ints in [
        vec![(i::vehicle_level, 0)],
        vec![(i::solver, 1)],
        vec![(i::solver, 1), (i::vehicle_level, 0)],
    ] {
        let mut v = coast_store(&ints);
        let mut p = start(&mut v);
        run(&mut p, &mut v, 0.0, 20.0, 1e-3);
        let rel = v.real[r::veh_v] / cd.speed(v0, 20.0) - 1.0;
        assert!(rel.abs() < 1e-4, "{ints:?}: relative error {rel:e}");
    }
}

#[test]
fn coast_down_energy_balance_closes() {
    let mut v = coast_store(&[]);
    let mut p = start(&mut v);
    let e0 = v.real[r::E_mech_stored];
    run(&mut p, &mut v, 0.0, 30.0, 1e-3);
    let (_, losses, residual) = energy_balance(&v, e0);
    assert!(losses > 1e5);
    assert!(
        residual.abs() < 1e-4 * losses,
        "residual {residual} J of {losses} J"
    );
}

#[test]
fn brakes_hold_the_car_on_a_grade() {
    let grade = 0.1f64.atan();
    let mut v = store_with(
        &[(i::profile, 1)],
        &[(r::veh_grade, grade), (r::veh_brake_torque_cmd, 2000.0)],
        &[],
    );
    let mut p = start(&mut v);
    run(&mut p, &mut v, 0.0, 20.0, 1e-3);
    assert!(v.real[r::veh_v].abs() < 1e-6, "v = {}", v.real[r::veh_v]);
    let f_grade = 1500.0 * 9.81 * grade.sin();
    // brake force and torque are positive when opposing forward motion (m v' = ... - F_b,r):
    // holding against an uphill grade they point backwards, i.e. are negative
    let held = -(v.real[r::veh_F_brake_rear] + v.real[r::veh_T_brake_front] / 0.31);
    assert!(
        (held / f_grade - 1.0).abs() < 1e-3,
        "held {held} of {f_grade}"
    );
    // released: the car rolls back
    v.real[r::veh_brake_torque_cmd] = 0.0;
    run(&mut p, &mut v, 20.0, 1.0, 1e-3);
    assert!(v.real[r::veh_v] < -0.5);
}

#[test]
fn state_save_and_restore_continue_bit_identically() {
    let mut v = coast_store(&[]);
    v.real[r::eng_throttle_cmd] = 0.2;
    let mut p = start(&mut v);
    run(&mut p, &mut v, 0.0, 0.5, 1e-3);
    let mut w = StateWriter::default();
    p.save_state(&mut w);
    let saved_vars = v.clone();
    run(&mut p, &mut v, 0.5, 0.5, 1e-3);
    let first = v.clone();
    // into a fresh plant (the integrator is rebuilt lazily from the store)
    let mut q = Plant::new();
    let mut v2 = saved_vars;
    q.load_state(&mut StateReader::new(&w.buf)).expect("load");
    run(&mut q, &mut v2, 0.5, 0.5, 1e-3);
    assert_eq!(first, v2);
}

/// The line-pressure and clutch sub-memos kept from step to step are dropped when a
/// parameter changes: a tunable clutch parameter set in the middle of a slipping launch
/// gives the same bits as a fresh instance restored at that point (whose memos are empty).
#[test]
fn a_tunable_parameter_change_drops_the_kept_sub_memos() {
    let launch = |v: &mut VarStore| {
        let mut p = start(v);
        let _ = ramp_k1(&mut p, v, 6e5, 0.3, 0.25);
        p
    };
    let mut v = launch_store(&[]);
    let mut p = launch(&mut v);
    assert!(
        !v.boolean[b::clu1_stuck] && v.real[r::clu1_slip].abs() > 1.0,
        "K1 slipping: slip {}",
        v.real[r::clu1_slip]
    );
    let mut w = StateWriter::default();
    p.save_state(&mut w);
    // the aged fluid's Stribeck set for both clutches
    v.int[i::clutch_friction_set] = 1;
    let saved_vars = v.clone();
    run(&mut p, &mut v, 0.25, 0.1, 1e-3);
    let mut q = Plant::new();
    let mut v2 = saved_vars;
    q.load_state(&mut StateReader::new(&w.buf)).expect("load");
    run(&mut q, &mut v2, 0.25, 0.1, 1e-3);
    assert_eq!(v, v2);
    // and the change is seen at all (the clutch's torque differs from the unchanged run's)
    let mut v3 = launch_store(&[]);
    let mut p3 = launch(&mut v3);
    run(&mut p3, &mut v3, 0.25, 0.1, 1e-3);
    assert!(v3.real[r::clu1_T] != v.real[r::clu1_T]);
}

#[test]
fn engine_stops_and_never_reverses_without_combustion() {
    // fuel cut at idle: the engine runs down, stalls and stays at rest (no reverse)
    let mut v = store_with(&[(i::profile, 1)], &[], &[(b::eng_fuel_cut, true)]);
    let mut p = start(&mut v);
    run(&mut p, &mut v, 0.0, 5.0, 1e-3);
    assert!(!v.boolean[b::eng_running]);
    let w = v.real[r::eng_speed];
    // at rest up to round-off of the exponential Baumgarte decay, never reversing
    assert!((-1e-12..1e-3).contains(&w), "w_e = {w}");
    // switching the fuel back on does not restart it (no starter model)
    v.boolean[b::eng_fuel_cut] = false;
    run(&mut p, &mut v, 5.0, 1.0, 1e-3);
    assert!(!v.boolean[b::eng_running]);
    assert!(v.real[r::eng_speed] < 1e-3);
}

#[test]
fn one_long_communication_step_is_integrated_in_chunks() {
    // 11 s in one doStep at a 10 us fixed RK4 step: 1.1e6 internal steps, more than the
    // integrator takes in one call; the result is the coast-down closed form
    let mut v = coast_store(&[(i::solver, 1)]);
    v.real[r::solver_h_fixed] = 1e-5;
    let mut p = start(&mut v);
    run(&mut p, &mut v, 0.0, 11.0, 11.0);
    let cd = vehicle::CoastDown::neutral(&vehicle::VehicleParams::default(), 0.15);
    let rel = v.real[r::veh_v] / cd.speed(100.0 / 3.6, 11.0) - 1.0;
    assert!(rel.abs() < 1e-4, "relative error {rel:e}");
}

/// Launch in 1st from rest, rigid vehicle (§10 #13): K1 ramped 0 -> 6 bar in 0.3 s.
fn launch_store(extra_reals: &[(usize, f64)]) -> VarStore {
    let mut reals = vec![(r::init_speed, 0.0), (r::eng_throttle_cmd, 0.35)];
    reals.extend_from_slice(extra_reals);
    store_with(
        &[
            (i::profile, 1),
            (i::init_mode, 1),
            (i::init_gear, 1),
            (i::vehicle_level, 0),
            (i::clutch_cmd_mode, 1),
            (i::eng_spark_mode, 1),
        ],
        &reals,
        &[],
    )
}

fn ramp_k1(
    plant: &mut Plant,
    v: &mut VarStore,
    p_max: f64,
    t_ramp: f64,
    dur: f64,
) -> Vec<[f64; 9]> {
    let h = 1e-3;
    let mut log = ModelLog::default();
    let mut hist = Vec::new();
    for k in 0..(dur / h).round() as usize {
        let t = k as f64 * h;
        v.real[r::hyd_p_c1_cmd] = p_max * (t / t_ramp).min(1.0);
        plant.do_step(v, t, h, &mut log).expect("step");
        hist.push([
            t + h,
            v.real[r::clu1_slip],
            f64::from(u8::from(v.boolean[b::clu1_stuck])),
            v.real[r::clu1_T],
            v.real[r::eng_torque_brake] - v.real[r::hyd_T_pump],
            v.real[r::veh_F_roll] + v.real[r::veh_F_aero] + v.real[r::veh_F_grade],
            v.real[r::clu1_T_max],
            v.real[r::eng_speed],
            v.real[r::clu2_T],
        ]);
    }
    hist
}

#[test]
fn launch_locks_up_with_the_closed_form_stuck_torque_check13() {
    let mut v = launch_store(&[]);
    let mut p = start(&mut v);
    let hist = ramp_k1(&mut p, &mut v, 6e5, 0.3, 2.5);
    let lock = hist
        .iter()
        .position(|h| h[2] == 1.0)
        .expect("K1 never locked");
    // slip decreases monotonically into the band once the clutch torque exceeds the
    // engine's drive torque (before that the engine runs up against the slipping clutch)
    let grip = hist
        .iter()
        .position(|h| h[3] > h[4])
        .expect("clutch never overtook the engine");
    for w in hist[grip..lock].windows(2) {
        assert!(w[1][1] <= w[0][1] + 1e-9, "slip rose at t = {}", w[1][0]);
    }
    // stays stuck afterwards, with T_c = (J_v (T_e - T_pump - T_c2) + J_e T_L)/(J_e + J_v):
    // the spec's closed form plus the drag torque K2 takes from the engine to spin the free
    // shaft 2 along (J_2 w' = 0.9 N.m here, i.e. 1 percent of T_c)
    assert!(hist[lock..].iter().all(|h| h[2] == 1.0), "K1 broke loose");
    let r1 = 3.462 * 4.058;
    let j_v = 0.010 + (0.15 + 2.6 + (1500.0 + 2.4 / 0.31f64.powi(2)) * 0.31 * 0.31) / (r1 * r1);
    let j_e = 0.2;
    let last = hist.last().expect("history");
    let t_l = 0.31 * last[5] / r1;
    let tc_ref = (j_v * (last[4] - last[8]) + j_e * t_l) / (j_e + j_v);
    assert!(
        (last[3] / tc_ref - 1.0).abs() < 5e-3,
        "T_c {} vs {}",
        last[3],
        tc_ref
    );
    assert!(last[7] > 60.0, "engine stalled");
}

#[test]
fn stuck_clutch_breaks_away_at_its_static_capacity_check14() {
    let mut v = launch_store(&[]);
    let mut p = start(&mut v);
    ramp_k1(&mut p, &mut v, 6e5, 0.3, 1.5);
    assert!(v.boolean[b::clu1_stuck]);
    // ramp the pressure down slowly until the clutch slips
    let h = 1e-3;
    let mut log = ModelLog::default();
    let mut prev = (v.real[r::clu1_T], v.real[r::clu1_T_max]);
    let mut released = None;
    for k in 0..3000 {
        let t = 1.5 + k as f64 * h;
        v.real[r::hyd_p_c1_cmd] = (6e5 - 3e5 * (k as f64 * h)).max(0.0);
        p.do_step(&mut v, t, h, &mut log).expect("step");
        if !v.boolean[b::clu1_stuck] {
            released = Some(prev);
            break;
        }
        prev = (v.real[r::clu1_T], v.real[r::clu1_T_max]);
    }
    let (t_c, t_max) = released.expect("never broke away");
    // at the last stuck point the transmitted torque had reached the capacity
    assert!(
        (t_c.abs() / t_max - 1.0).abs() < 0.01,
        "T_c {t_c} vs capacity {t_max}"
    );
}

#[test]
fn adiabatic_clutch_heat_equals_the_slip_energy_check15() {
    let mut v = launch_store(&[(r::clu1_G_0, 0.0), (r::clu1_g_q, 0.0)]);
    let t0 = v.real[r::init_T_oil];
    let mut p = start(&mut v);
    ramp_k1(&mut p, &mut v, 6e5, 0.3, 3.0);
    // settle: surface and pack equalise
    run(&mut p, &mut v, 3.0, 2.0, 1e-3);
    let heat = 100.0 * (v.real[r::clu1_T_surf] - t0) + 1000.0 * (v.real[r::clu1_T_pack] - t0);
    let e = v.real[r::E_clutch1];
    assert!(e > 1e3, "launch energy {e} J");
    assert!(
        (heat / e - 1.0).abs() < 1e-3,
        "heat {heat} J vs slip energy {e} J"
    );
}

#[test]
fn launch_energy_balance_closes_check22() {
    let mut v = launch_store(&[]);
    let mut p = start(&mut v);
    let e0 = v.real[r::E_mech_stored];
    ramp_k1(&mut p, &mut v, 6e5, 0.3, 3.0);
    let (supplied, _, residual) = energy_balance(&v, e0);
    assert!(supplied > 1e4);
    assert!(
        residual.abs() < 1e-3 * supplied,
        "residual {residual} J of {supplied} J"
    );
}

#[test]
fn gear_engages_at_standstill_and_stays_in_the_detent_check19() {
    // vehicle and shaft 1 at rest (clutches open, shaft 1 dragged only by K1), N88 on
    // with the multiplexer in A: SF13 to 1st through P0..P4 (reduced actuation, 450 N)
    let mut v = store_with(&[(i::profile, 1)], &[], &[(b::hyd_u_N88, true)]);
    let mut p = start(&mut v);
    let h = 1e-3;
    let mut log = ModelLog::default();
    let mut phases = vec![];
    let mut t_engaged = None;
    for k in 0..300 {
        p.do_step(&mut v, k as f64 * h, h, &mut log).expect("step");
        let ph = v.int[i::syn_phase_SF13];
        if phases.last() != Some(&ph) {
            phases.push(ph);
        }
        if ph == 4 && t_engaged.is_none() {
            t_engaged = Some((k + 1) as f64 * h);
        }
    }
    let t4 = t_engaged.expect("1st never engaged");
    assert_eq!(v.int[i::dct_gear_1], 1);
    assert!(phases.windows(2).all(|w| w[1] >= w[0]), "phases {phases:?}");
    // reduced actuation: a 450 N force through a 20 ms lag (the 30-90 ms window of
    // the spec is the full hydraulic path); the closed form of the fork ODE gives ~15 ms
    assert!((0.008..0.030).contains(&t4), "engaged after {t4} s");
    assert!(v.real[r::act_x_SF13] > 7.8e-3);
    // valve off: the detent keeps the gear in
    v.boolean[b::hyd_u_N88] = false;
    run(&mut p, &mut v, 0.3, 0.5, h);
    assert_eq!(v.int[i::dct_gear_1], 1);
    assert_eq!(v.int[i::syn_phase_SF13], 4);
}

#[test]
fn preselection_synchronises_shaft_2_check20() {
    // driving in 1st with K1 closed at 3000 rpm; N90 on: SF24 pushes 2nd's synchronizer.
    // A fast actuator (tau_F 0.1 ms) gives the spec's constant axial force (450 N minus
    // the detent at s1 = 407.6 N).
    let w0 = 3000.0 * std::f64::consts::PI / 30.0;
    let r1 = 3.462 * 4.058;
    let mut v = store_with(
        &[
            (i::profile, 1),
            (i::init_mode, 1),
            (i::init_gear, 1),
            (i::clutch_cmd_mode, 1),
        ],
        &[
            (r::init_speed, w0 / r1 * 0.31),
            (r::hyd_p_c1_cmd, 1.5e6),
            (r::eng_throttle_cmd, 0.2),
            (r::act_tau_F, 1e-4),
        ],
        &[],
    );
    let mut p = start(&mut v);
    run(&mut p, &mut v, 0.0, 0.5, 1e-3); // shaft 2 dragged near engine speed by K2
    v.boolean[b::hyd_u_N90] = true;
    let h = 1e-4;
    let mut log = ModelLog::default();
    let mut torque_prev = 0.0;
    let (mut t_p1, mut t_p2, mut dw_p1, mut dw_p2) = (None, None, 0.0, 0.0);
    let (mut w2_p1, mut w2_p2, mut momentum) = (0.0, 0.0, 0.0);
    for k in 0..3000 {
        let t = 0.5 + k as f64 * h;
        p.do_step(&mut v, t, h, &mut log).expect("step");
        let ph = v.int[i::syn_phase_SF24];
        if ph == 1 {
            if t_p1.is_none() {
                t_p1 = Some(t + h);
                dw_p1 = v.real[r::syn_dw_g2];
                w2_p1 = v.real[r::dct_w_in2];
            } else {
                // trapezoid-free: torques are those at the step end, held over the next step
                momentum += torque_prev * h;
            }
            // the fork is held at s1 while the speeds differ
            assert!(
                (v.real[r::act_x_SF24] - 3.0e-3).abs() < 1e-6,
                "not held at s1"
            );
        }
        if ph >= 2 && t_p1.is_some() && t_p2.is_none() {
            t_p2 = Some(t + h);
            dw_p2 = v.real[r::syn_dw_g2];
            w2_p2 = v.real[r::dct_w_in2];
            momentum += torque_prev * h;
        }
        torque_prev = v.real[r::clu2_T] - v.real[r::syn_T_g2] / 2.05;
    }
    let (t1, t2) = (
        t_p1.expect("never blocked"),
        t_p2.expect("never synchronised"),
    );
    assert_eq!(v.int[i::dct_gear_2], 2, "2nd not preselected");
    assert!(dw_p2.abs() <= 0.5 + 1e-6, "released at slip {dw_p2}");
    // momentum balance of shaft 2 over the synchronisation (profile 1, no spin losses):
    // J_2 (w_2(t2) - w_2(t1)) = integral of (T_c2 - T_syn,2 / i_2) dt
    let j_eq = 0.008 * 2.05 * 2.05;
    let d_dw = (dw_p1 - dw_p2).abs();
    let dw2 = w2_p2 - w2_p1;
    assert!(
        (0.008 * dw2 / momentum - 1.0).abs() < 0.01,
        "J dw {} vs {momentum}",
        0.008 * dw2
    );
    // t_sync = J_2 i_2^2 |dw| / (T_cone/F F_ax); K2 drag may shift it by up to 20 percent
    let t_cone_per_f = 3.0 * 0.10 * 0.045 / 6.5f64.to_radians().sin();
    let t_ref = j_eq * d_dw / (t_cone_per_f * 407.6);
    let t_sync = t2 - t1;
    assert!(
        (t_sync / t_ref - 1.0).abs() < 0.2,
        "t_sync {t_sync} vs {t_ref}"
    );
    assert!(v.real[r::E_sync] > 0.0);
}

#[test]
fn two_dogs_on_one_shaft_are_a_tie_up_that_stops_the_driveline_check25() {
    // at rest both forks of shaft 1 engage at once (1st and 5th: no slip to block them);
    // then K1 closes with the throttle open: the locked shaft holds the car
    let mut v = store_with(
        &[
            (i::profile, 1),
            (i::syn_cmd_mode, 1),
            (i::clutch_cmd_mode, 1),
        ],
        &[(r::syn_F_cmd_SF13, 450.0), (r::syn_F_cmd_SF5N, 450.0)],
        &[],
    );
    let mut p = start(&mut v);
    run(&mut p, &mut v, 0.0, 0.3, 1e-3);
    assert!(v.boolean[b::dct_tieup_fault]);
    assert_eq!((v.int[i::syn_phase_SF13], v.int[i::syn_phase_SF5N]), (4, 4));
    v.real[r::hyd_p_c1_cmd] = 1.0e6;
    v.real[r::eng_throttle_cmd] = 0.3;
    run(&mut p, &mut v, 0.3, 3.0, 1e-3);
    assert!(v.real.iter().all(|x| x.is_finite()));
    assert!(v.boolean[b::dct_tieup_fault]);
    assert!(
        v.real[r::dct_w_diff].abs() < 1e-6,
        "w_d {}",
        v.real[r::dct_w_diff]
    );
    // the car only rocks on the half-shaft compliance against the locked carrier
    assert!(v.real[r::veh_v].abs() < 1e-4);
    assert!(v.real[r::dct_w_in1].abs() < 1e-6);
    // the engine either stalled against the locked clutch or slips it
    assert!(!v.boolean[b::eng_running] || !v.boolean[b::clu1_stuck]);
}
