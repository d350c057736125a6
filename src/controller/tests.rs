//! Controller-level tests: safe state on implausible sensors, neutral, state round trip.

use super::*;

fn sensors_idle() -> Sensors {
    Sensors {
        w_e: 750.0 * RPM,
        w_in: [5.0, 5.0],
        w_out: 0.0,
        p_c: [0.0, 0.0],
        p_line: 10.0 * BAR,
        p_man: 0.3e5,
        x_fork: [8e-3, 8e-3, -8.5e-3, 0.0],
        oil_t: 353.0,
        range_fault: false,
    }
}

#[test]
fn implausible_sensor_opens_both_clutches() {
    let p = Params::default();
    let mut c = Controller::new();
    let s = sensors_idle();
    c.initialize(&p, &s);
    let d = Driver {
        pedal: 0.3,
        selector: 1,
        ..Driver::default()
    };
    for _ in 0..300 {
        c.tick(&p, &s, &d);
    }
    // launching with 1st and 2nd engaged: K1 carries torque
    assert!(c.out.i_clutch[0] > 0.2, "{:?}", c.out);
    let mut bad = s;
    bad.w_out = f64::NAN;
    c.tick(&p, &bad, &d);
    assert_eq!(c.out.i_clutch, [0.0, 0.0]);
    assert_eq!(c.diag.phase, 6);
    assert_ne!(c.diag.fault & interlocks::SENSOR, 0);
    let mut rail = s;
    rail.range_fault = true;
    let mut c2 = Controller::new();
    c2.initialize(&p, &s);
    for _ in 0..300 {
        c2.tick(&p, &s, &d);
    }
    c2.tick(&p, &rail, &d);
    assert_eq!(c2.out.i_clutch, [0.0, 0.0]);
    assert_eq!(c2.out.valves, [false; 4]);
}

#[test]
fn neutral_keeps_both_clutches_at_standby() {
    let p = Params::default();
    let mut c = Controller::new();
    let s = sensors_idle();
    c.initialize(&p, &s);
    let d = Driver {
        pedal: 0.5,
        selector: 0,
        ..Driver::default()
    };
    for _ in 0..500 {
        c.tick(&p, &s, &d);
        assert!(c.p_cmd[0] <= p.clutch[0].p_kp - 0.3 * BAR + 1e-9);
        assert!(c.p_cmd[1] <= p.clutch[1].p_kp - 0.3 * BAR + 1e-9);
    }
    assert_eq!(c.diag.phase % 10, 8);
}

#[test]
fn saved_state_continues_bit_identically() {
    let p = Params::default();
    let mut a = Controller::new();
    let s = sensors_idle();
    a.initialize(&p, &s);
    let d = Driver {
        pedal: 0.3,
        selector: 1,
        ..Driver::default()
    };
    for _ in 0..123 {
        a.tick(&p, &s, &d);
    }
    let snap = a.save();
    let mut b = Controller::new();
    b.load(&snap).unwrap();
    assert_eq!(a, b);
    let mut s2 = s;
    for k in 0..200 {
        s2.w_e = 750.0 * RPM + f64::from(k) * 0.1;
        a.tick(&p, &s2, &d);
        b.tick(&p, &s2, &d);
    }
    assert_eq!(a.save(), b.save());
    assert!(b.load(&snap[..snap.len() - 1]).is_err());
}

#[test]
fn output_observer_predicts_with_the_adapted_friction_set() {
    // launch in 1st with K1 slipping at 3 bar: the observer's model acceleration is the
    // clutch torque of the static model over the output inertia; with the adapted set at
    // μ × 0.8 it predicts less output acceleration than with θ_nom (the feedforward's set:
    // with θ_nom after a friction drop ω̂_out ran ahead of the output)
    let p = Params::default();
    let mut s = sensors_idle();
    s.p_c = [3.0 * BAR, 0.0];
    let d = Driver {
        pedal: 0.3,
        selector: 1,
        ..Driver::default()
    };
    let mut nominal = Controller::new();
    nominal.initialize(&p, &s);
    let mut adapted = nominal.clone();
    let mut th = p.theta_nom[0];
    th.mu_s *= 0.8;
    th.mu_k *= 0.8;
    th.mu_v *= 0.8;
    // (set by the FMU layer from the estimator; the tick only reads it)
    adapted.theta_adapt[0] = Some(th);
    for _ in 0..50 {
        nominal.tick(&p, &s, &d);
        adapted.tick(&p, &s, &d);
    }
    let (wn, wa) = (nominal.obs.w, adapted.obs.w);
    assert!(wn > 0.0 && wa > 0.0 && wa < 0.99 * wn, "{wn} {wa}");
}

#[test]
fn tip_out_dashpot_holds_while_the_torque_falls_fast_and_follows_a_rising_pedal() {
    let h = 1e-3;
    // a rising (or equal) driver's throttle passes at once
    assert_eq!(tip_out_dashpot(0.6, 0.2, 5.0, h), 0.6);
    assert_eq!(tip_out_dashpot(0.2, 0.2, 5.0, h), 0.2);
    // falling while T̂_e falls faster than TIP_OUT_RATE: held
    let fast = 1.01 * TIP_OUT_RATE * h;
    assert_eq!(tip_out_dashpot(0.03, 0.3, fast, h), 0.3);
    // falling with the torque falling slower: at most h/TIP_OUT_TAU of the opening per period
    let slow = 0.99 * TIP_OUT_RATE * h;
    let a = tip_out_dashpot(0.03, 0.3, slow, h);
    assert!((a - 0.3 * (1.0 - h / TIP_OUT_TAU)).abs() < 1e-15, "{a}");
    // ... and not below the pedal's throttle when that is closer
    assert_eq!(tip_out_dashpot(0.299, 0.3, slow, h), 0.299);
    // with the torque steady a lift from 0.3 to 0.03 rad takes TIP_OUT_TAU ln 10 (±1 period)
    let (mut x, mut n) = (0.3, 0);
    while x > 0.03 + 1e-12 {
        x = tip_out_dashpot(0.03, x, 0.0, h);
        n += 1;
    }
    let t = f64::from(n) * h;
    let want = TIP_OUT_TAU * 10f64.ln();
    assert!((t - want).abs() <= 2.0 * h, "{t} vs {want}");
}

#[test]
fn cooling_on_demand_closes_n218_for_cold_oil_unless_the_sensor_is_suspect() {
    let p = Params::default();
    let cold = p.t_cool_on - 40.0;
    assert_eq!(super::cooling_command(&p, cold, false), 0.1);
    assert_eq!(
        super::cooling_command(&p, p.t_cool_on, false),
        p.i_cool_base
    );
    assert_eq!(
        super::cooling_command(&p, p.t_cool_on + 20.0, false),
        p.i_cool_base
    );
    // an implausible or missing oil temperature cools as if warm
    assert_eq!(super::cooling_command(&p, cold, true), p.i_cool_base);
    assert_eq!(super::cooling_command(&p, f64::NAN, false), p.i_cool_base);
}

#[test]
fn the_feedforward_takes_the_shear_torque_at_the_estimated_surface_temperature() {
    // t_surf set (the estimator's thermal model): b_v at that temperature; unset (0 or
    // NaN, no estimator): at the sump temperature; the contact friction unchanged
    let p = Params::default();
    let mut c = Controller::new();
    let sump = 353.0;
    for unset in [0.0, f64::NAN] {
        c.t_surf = [unset; 2];
        let th = c.theta_now(&p, sump);
        for (t, nom) in th.iter().zip(&p.theta_nom) {
            assert_eq!(*t, nom.at_surface(sump));
        }
    }
    c.t_surf = [330.0, 400.0];
    let th = c.theta_now(&p, sump);
    assert_eq!(th[0].b_v, p.theta_nom[0].b_v * model::shear_factor(330.0));
    assert_eq!(th[1].b_v, p.theta_nom[1].b_v * model::shear_factor(400.0));
    assert!(th[0].b_v > 2.5 * p.theta_nom[0].b_v && th[1].b_v < p.theta_nom[1].b_v);
    assert_eq!(th[1].mu_k, p.theta_nom[1].mu_k);
}
