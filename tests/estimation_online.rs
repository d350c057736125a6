//! Online estimator (estimation-and-control.md §3.8/§3.9) on the synthetic twin launch:
//! no heap allocation per step, convergence to known parameters, PE gating, state round trip,
//! NaN handling, and the E9b identity "RLS with λ = 1 = batch LS on the same samples".
//! Separate test binary because it installs the counting global allocator.

mod common;
mod twin;

use common::allocs;
use dct::estimation::batch;
use dct::estimation::friction_model::ClutchNominal;
use dct::estimation::offline::{estimate, OfflineConfig, Signals};
use dct::estimation::online::{OnlineConfig, OnlineEstimator, OnlineInputs};
use dct::estimation::rls::{Rls, RlsConfig};
use dct::estimation::stribeck::{regressor, StribeckParams};
use twin::{launch_twin, launch_twin_clutch, Twin};

fn inputs(tw: &Twin, i: usize) -> OnlineInputs {
    let r = &tw.rows[i];
    let c = |n: &str| r[tw.col(n)];
    OnlineInputs {
        eng_speed: c("eng_speed"),
        dct_w_in1: c("dct_w_in1"),
        dct_w_in2: c("dct_w_in2"),
        hyd_p_c1: c("hyd_p_c1"),
        hyd_p_c2: c("hyd_p_c2"),
        hyd_p_line: c("hyd_p_line"),
        eng_p_man: c("eng_p_man"),
        oil_t: c("oil_T"),
        eng_spark_adv: c("eng_spark_adv"),
    }
}

fn aged() -> StribeckParams {
    StribeckParams {
        mu_s: 0.135,
        mu_k: 0.115,
        ..StribeckParams::healthy()
    }
}

/// The twin followed by 50 ms at lock (slip 0) so that the window closes.
fn run(est: &mut OnlineEstimator, tw: &Twin) -> (u64, dct::estimation::online::OnlineOutputs) {
    let all: Vec<OnlineInputs> = (0..tw.rows.len())
        .map(|i| inputs(tw, i))
        .chain((0..50).map(|_| {
            let mut u = inputs(tw, tw.rows.len() - 1);
            u.dct_w_in1 = u.eng_speed;
            u
        }))
        .collect();
    let before = allocs();
    let mut out = est.step(&all[0]);
    for u in &all[1..] {
        out = est.step(u);
    }
    (allocs() - before, out)
}

#[test]
fn step_does_not_allocate_and_converges_from_nominal_to_aged() {
    // Start at the healthy nominal; the twin has the aged set (negative slope).
    let tw = launch_twin(aged(), None);
    let mut est = OnlineEstimator::new(OnlineConfig::default()).unwrap();
    let (n_alloc, out) = run(&mut est, &tw);
    assert_eq!(n_alloc, 0, "heap allocations in OnlineEstimator::step");
    let k1 = out.clutch[0];
    let th = k1.theta_ref;
    assert!(k1.updates > 500, "updates {}", k1.updates);
    assert!(k1.valid, "accepted after one launch (cond {})", k1.cond);
    // one launch: μ_k and μ_s recovered (§6.4 online: within 5 % after the step)
    assert!((th.mu_k / 0.115 - 1.0).abs() < 0.02, "{th:?}");
    assert!((th.mu_s / 0.135 - 1.0).abs() < 0.05, "{th:?}");
    assert!(th.mu_s > th.mu_k, "negative slope detected");
    // clutch 2 never engaged: stays at nominal, not valid
    assert_eq!(out.clutch[1].updates, 0);
    assert!(!out.clutch[1].valid);
    assert_eq!(out.clutch[1].theta_ref, StribeckParams::healthy());
}

#[test]
fn a_weak_return_spring_reads_as_friction_unless_the_kiss_point_is_given() {
    // the unit's K1 return spring 15 % weak (issue 16 item 4): at a given pressure its pack
    // carries 0.15 F_rs0 = 120 N more than the nominal film model says
    let mut c1 = ClutchNominal::k1();
    c1.f_rs0 *= 0.85;
    let tw = launch_twin_clutch(aged(), None, c1);
    let mu_k = |est: &mut OnlineEstimator| {
        let (_, out) = run(est, &tw);
        assert!(out.clutch[0].valid, "{:?}", out.clutch[0]);
        out.clutch[0].theta_ref.mu_k
    };
    // with the nominal preload the missing spring force reads as a higher μ
    let mut est = OnlineEstimator::new(OnlineConfig::default()).unwrap();
    let biased = mu_k(&mut est) / 0.115 - 1.0;
    assert!(biased > 0.03, "{biased}");
    // given the kiss point a fill reads on this unit (piston advancing: spring at the kiss
    // travel plus the seal's friction, what the fill adaptation learns), μ_k is the truth's
    let p_kp = (c1.f_rs0 + c1.k_rs * c1.x_kiss + c1.f_seal) / c1.a_p;
    let mut est = OnlineEstimator::new(OnlineConfig::default()).unwrap();
    est.set_kiss_points([p_kp, f64::NAN]);
    let err = mu_k(&mut est) / 0.115 - 1.0;
    eprintln!("mu_k error: nominal preload {biased:+.4}, kiss point given {err:+.4}");
    assert!(err.abs() < 0.01, "{err} (nominal preload: {biased})");
}

#[test]
fn short_window_is_not_accepted() {
    // only the first 250 ms of engagement: too little slip coverage -> not valid
    let mut tw = launch_twin(aged(), None);
    tw.rows.truncate(450);
    let mut est = OnlineEstimator::new(OnlineConfig::default()).unwrap();
    let (_, out) = run(&mut est, &tw);
    assert!(out.clutch[0].updates > 0);
    assert!(!out.clutch[0].valid);
}

#[test]
fn a_window_above_the_stribeck_region_keeps_the_curve_shape() {
    // §3.6 reduced model per window: the launch cut where the slip is still above
    // 3 ω_st = 24 rad/s (then locked): no sample in the Stribeck region, so μ_s moves with
    // μ_k at the nominal ratio μ_s/μ_k = 0.8 (the free fit would have nothing to take the
    // aged μ_s = 0.135 from), while μ_k comes from the data; reported as reduced. The window is
    // accepted by the reduced model's §3.9 checks (issue 16 item 5: the level μ_k needs one
    // filled slip bin, not the sweep of ≥ 3 bins and a 10:1 slip range the full model needs,
    // which this window, slip 30-230 rad/s, does not have), so it would be published.
    let mut tw = launch_twin(aged(), None);
    let slip = |r: &Vec<f64>| r[tw.col("eng_speed")] - r[tw.col("dct_w_in1")];
    let cut = tw
        .rows
        .iter()
        .enumerate()
        .skip(300)
        .find(|(_, r)| slip(r) < 30.0)
        .map(|(i, _)| i)
        .unwrap();
    tw.rows.truncate(cut);
    let mut est = OnlineEstimator::new(OnlineConfig::default()).unwrap();
    let (_, out) = run(&mut est, &tw);
    let k1 = out.clutch[0];
    assert_eq!(k1.windows, 1);
    assert!(k1.updates > 200, "updates {}", k1.updates);
    assert!(k1.reduced[0], "{:?}", k1.reduced);
    let th = k1.theta_ref;
    let nom = StribeckParams::healthy();
    assert!(
        (th.mu_s / th.mu_k - nom.mu_s / nom.mu_k).abs() < 1e-9,
        "{th:?}"
    );
    assert!((th.mu_k / 0.115 - 1.0).abs() < 0.02, "{th:?}");
    assert!(k1.valid, "{k1:?}");
    assert!(k1.slip_range[1] / k1.slip_range[0] < 10.0, "{k1:?}");
    // the same data with the per-window choice off: μ_s is whatever the residual pushes
    let free = OnlineConfig {
        stribeck_min_samples: 0,
        vif_max: f64::INFINITY,
        ..OnlineConfig::default()
    };
    let mut est = OnlineEstimator::new(free).unwrap();
    let (_, out) = run(&mut est, &tw);
    assert_eq!(out.clutch[0].reduced, [false, false]);
    assert!((out.clutch[0].theta_ref.mu_s - th.mu_s).abs() > 1e-6);
    // ... and its window is judged by the full model's coverage rule: refused
    assert!(!out.clutch[0].valid, "{:?}", out.clutch[0]);
}

#[test]
fn launch_whose_slip_stays_above_15_rad_s_is_accepted_with_mu_s_tied() {
    // issue 16 item 5: the whole aged launch, but the estimator's gate at s_min = 15 rad/s
    // (as a launch that locks up fast gives it): the window reaches 15-24 rad/s with fewer
    // than 20 samples in the Stribeck region, so μ_s moves with μ_k; the window is accepted
    // and its curve is within 5 % of the truth over the slip it saw
    let tw = launch_twin(aged(), None);
    let cfg = OnlineConfig {
        s_min: 15.0,
        ..OnlineConfig::default()
    };
    let mut est = OnlineEstimator::new(cfg).unwrap();
    let (_, out) = run(&mut est, &tw);
    let k1 = out.clutch[0];
    assert_eq!(k1.windows, 1);
    assert!(k1.valid, "{k1:?}");
    assert!(k1.slip_range[0] >= 15.0, "{k1:?}");
    assert!(k1.reduced[0], "{k1:?}");
    let truth = aged();
    let e = dct::estimation::accuracy::curve_error(
        |s| k1.theta_ref.mu(s),
        |s| truth.mu(s),
        k1.slip_range[0],
        k1.slip_range[1].min(200.0),
        100,
    );
    eprintln!("e_mu {e}");
    assert!(e < 0.05, "e_mu {e}: {k1:?}");
}

#[test]
fn save_restore_continues_bit_identically_and_nan_is_rejected() {
    let tw = launch_twin(StribeckParams::healthy(), None);
    let mut a = OnlineEstimator::new(OnlineConfig::default()).unwrap();
    let half = tw.rows.len() / 2;
    for i in 0..half {
        a.step(&inputs(&tw, i));
    }
    let mut buf = vec![0.0; OnlineEstimator::STATE_LEN];
    a.save(&mut buf).unwrap();
    let mut b = OnlineEstimator::new(OnlineConfig::default()).unwrap();
    b.restore(&buf).unwrap();
    for i in half..tw.rows.len() {
        let u = inputs(&tw, i);
        let (oa, ob) = (a.step(&u), b.step(&u));
        assert_eq!(format!("{oa:?}"), format!("{ob:?}"), "row {i}");
    }
    assert!(b.restore(&buf[..10]).is_err());
    // NaN: no update, estimate kept, not valid
    let before = a.step(&inputs(&tw, tw.rows.len() - 1)).clutch[0];
    let mut u = inputs(&tw, tw.rows.len() - 1);
    u.hyd_p_c1 = f64::NAN;
    let o = a.step(&u).clutch[0];
    assert!(!o.valid);
    assert_eq!(o.theta_ref, before.theta_ref);
    assert_eq!(o.updates, before.updates);
}

#[test]
fn rls_lambda_one_equals_batch_on_the_offline_samples() {
    // E9b: the shared regression core — with λ = 1 and a vague prior, RLS over the offline
    // contact samples (shape held at the offline ω_st, δ) equals the batch LS to 1e-6 (prior
    // σ_0 = 1e3 in scaled units: its weight is ~1e-10 of the data; a far vaguer prior,
    // 1e4, costs the Joseph-form update ~3e-6 in precision on the weakly excited μ_v).
    let tw = launch_twin(StribeckParams::healthy(), None);
    let names: Vec<&str> = tw.names.iter().map(|s| s.as_str()).collect();
    let mut text = names.join(",") + "\n";
    for r in &tw.rows {
        text += &r
            .iter()
            .map(|v| format!("{v:e}"))
            .collect::<Vec<_>>()
            .join(",");
        text += "\n";
    }
    let log = dct::estimation::log::Log::parse(&text).unwrap();
    let res = estimate(
        &Signals::from_log(&log, false).unwrap(),
        &OfflineConfig::new(1),
    )
    .unwrap();
    let (w, d) = (res.fit.params.w_st, res.fit.params.delta);
    let n = res.samples.len();
    let phi = nalgebra::DMatrix::from_fn(n, 4, |i, j| regressor(&res.samples[i], w, d)[j]);
    let y = nalgebra::DVector::from_fn(n, |i, _| res.samples[i].y);
    let b = batch::solve(&phi, &y).unwrap();
    let cfg = RlsConfig {
        lambda: 1.0,
        sigma0: 1e3,
        trace_max: 1e12,
        jump_threshold: 1e300,
        ..RlsConfig::default()
    };
    let mut r = Rls::new([0.1, 0.1, 1e-5, 1.0], [0.1, 0.1, 5e-5, 1.0], cfg).unwrap();
    for x in &res.samples {
        r.update(&regressor(x, w, d), x.y);
    }
    let th = r.theta();
    for (j, (t_rls, t_batch)) in th.iter().zip(b.theta.iter()).enumerate() {
        assert!(
            ((t_rls - t_batch) / t_batch).abs() < 1e-6,
            "{j}: {t_rls} vs {t_batch}"
        );
    }
}

#[test]
fn e9b_online_lambda_one_equals_batch_on_its_own_windows() {
    // E9b on the online estimator itself: two launches of the twin back to back (the second
    // with μ × 0.8, i.e. two windows and a step, as E9), replayed through OnlineEstimator with
    // forgetting off (λ = 1, no jump reset, trace bound inactive, vague prior σ_0 = 1e2); the
    // samples it gives its RLS (the causal gating, SVF filtering and settling of §3.8, tapped)
    // are then fitted window by window by least squares in information form with the same
    // held shape and, per window, the §3.6 model the estimator reports (`reduced`: μ_s / μ_v
    // tied to μ_k at their ratios at the window start, a KKT solve): equal to 1e-6 relative in
    // every parameter (μ_v relative to its nominal size, see below).
    let a = launch_twin(StribeckParams::healthy(), None);
    let low = StribeckParams {
        mu_s: 0.08,
        mu_k: 0.10,
        mu_v: 4e-5,
        ..StribeckParams::healthy()
    };
    let b = launch_twin(low, None);
    let sigma0 = 1e2;
    let cfg = OnlineConfig {
        rls: RlsConfig {
            lambda: 1.0,
            sigma0,
            trace_max: 1e12,
            jump_threshold: 1e300,
            ..RlsConfig::default()
        },
        ..OnlineConfig::default()
    };
    let mut est = OnlineEstimator::new(cfg).unwrap();
    // samples per window, and the model each window end reports
    let mut windows: Vec<Vec<([f64; 4], f64)>> = vec![Vec::new()];
    let mut reduced = Vec::new();
    let mut out = None;
    for tw in [&a, &b] {
        let n = tw.rows.len();
        let rows = (0..n).map(|i| inputs(tw, i)).chain((0..100).map(|_| {
            let mut u = inputs(tw, n - 1);
            u.dct_w_in1 = u.eng_speed;
            u
        }));
        for u in rows {
            let cur = windows.last_mut().unwrap();
            let o = est.step_tapped(&u, &mut |k, phi, y| {
                if k == 0 {
                    cur.push((phi, y));
                }
            });
            if o.clutch[0].windows > reduced.len() as u64 {
                reduced.push(o.clutch[0].reduced);
                windows.push(Vec::new());
            }
            out = Some(o);
        }
    }
    let out = out.unwrap();
    assert_eq!(out.clutch[0].windows, 2, "two windows");
    windows.pop();
    assert!(windows.iter().all(|w| w.len() > 250), "samples per window");
    // the twin's launches are the low-slip sweep of a launch (μ_s determined) with F tied to
    // s (the F·s column's variance inflation above 10: μ_v tied to μ_k), so the constrained
    // path is what is compared
    assert!(
        reduced.iter().all(|r| !r[0]) && reduced.iter().any(|r| r[1]),
        "{reduced:?}"
    );
    // the batch side, scaled by the nominal magnitudes (conditioning only)
    let nominal = StribeckParams::healthy().to_array();
    let sc = nominal.map(|v| v.abs().max(1e-5));
    let mut theta = nalgebra::DVector::from_fn(4, |j, _| nominal[j] / sc[j]);
    let mut info = nalgebra::DMatrix::<f64>::identity(4, 4) / (sigma0 * sigma0);
    for (w, red) in windows.iter().zip(&reduced) {
        let n = w.len();
        let phi = nalgebra::DMatrix::from_fn(n, 4, |i, j| w[i].0[j] * sc[j]);
        let y = nalgebra::DVector::from_fn(n, |i, _| w[i].1);
        let a_full = &info + phi.transpose() * &phi;
        let rhs = &info * &theta + phi.transpose() * &y;
        let tied: Vec<usize> = [1, 2].into_iter().filter(|&p| red[p - 1]).collect();
        let q = tied.len();
        let mut kkt = nalgebra::DMatrix::zeros(4 + q, 4 + q);
        kkt.view_mut((0, 0), (4, 4)).copy_from(&a_full);
        let mut r = nalgebra::DVector::zeros(4 + q);
        r.rows_mut(0, 4).copy_from(&rhs);
        for (m, &p) in tied.iter().enumerate() {
            // Δθ_p = (θ_p/θ_0) Δθ_0 in original units, i.e. c = −(θ_p/θ_0) e_0 + e_p
            let ratio = theta[p] * sc[p] / (theta[0] * sc[0]);
            let mut c = nalgebra::DVector::zeros(4);
            c[0] = -ratio * sc[0];
            c[p] = sc[p];
            kkt.view_mut((0, 4 + m), (4, 1)).copy_from(&c);
            kkt.view_mut((4 + m, 0), (1, 4)).copy_from(&c.transpose());
            r[4 + m] = c.dot(&theta);
        }
        theta = kkt.lu().solve(&r).unwrap().rows(0, 4).into_owned();
        info = a_full;
    }
    let th = out.clutch[0].theta_ref.to_array();
    // relative to the parameter, or to its nominal size where the fitted value is near zero
    // (μ_v: §3.10 takes its error absolute)
    for j in 0..4 {
        let (t_rls, t_batch) = (th[j], theta[j] * sc[j]);
        let size = t_batch.abs().max(nominal[j].abs());
        assert!(
            ((t_rls - t_batch) / size).abs() < 1e-6,
            "{j}: online {t_rls} vs batch {t_batch}"
        );
    }
}
