//! `dct-estimate` — offline wet-clutch friction estimator (estimation-and-control.md §3.1,
//! §3.7; log format of `interface.md`).
//!
//! ```text
//! dct-estimate LOG.csv --clutch 1|2 [--json OUT.json] [--w-in W]
//!              [--derivative auto|sg|butter] [--sg-window N] [--online]
//!              [--j-e-scale X] [--t-e-scale X] [--road-load-scale X] [--nominal-j-e]
//!              [--s-min S]
//! ```
//! `--derivative auto` (default) takes a cubic Savitzky–Golay window from the measured
//! engine-speed noise σ̂ (11 + 86 σ̂ samples, odd, at most 61); `--sg-window N` forces a
//! window (`--derivative sg` alone: the §3.4 default 31), `--derivative butter` the 25 Hz
//! zero-phase Butterworth with central differences. `--w-in` is the drum-side weight of the
//! fused torque (default 1, see `estimation::offline`). `--online` replays the log through the
//! controller's online estimator (`estimation::online`, SVF + RLS, defaults of §3.8) instead
//! and reports its estimate after the last engagement window (and at every window end).
//! `--j-e-scale`, `--t-e-scale`, `--road-load-scale` put a model error into the offline
//! estimator's nominal model (E14): `J_e`, the engine torque estimate `T̂_e` and the road-load
//! coefficients (rolling and aerodynamic) are multiplied by the factor (default 1).
//! The offline fit estimates the engine-inertia error jointly with the friction
//! (`OfflineConfig::estimate_j_e`, reported as `engine_inertia`); `--nominal-j-e` holds `J_e`
//! at the nominal value instead (§3.3 as written). `--s-min S` sets the gates' minimum slip
//! `|Δω| > S` rad/s (default 1, §3.7 item 1) of the offline and the online estimator.
//! Where the data do not determine every Stribeck parameter the fit is the §3.6 reduced model
//! (`estimation::offline`, step 8): the summary marks the held parameters ("held at the
//! prior", "tied to mu_k"), the JSON has `"model": "reduced"` and `held_parameters` (each with
//! its value or ratio and the reason), and the notes say why.
//!
//! Reads a CSV log with interface names (extra columns ignored; only sensor signals are used),
//! prints a summary and, with `--json`, writes the fitted parameters, standard errors, sample
//! counts, quality measures, `mu_vs_slip` (50 slip speeds spanning the data) and the μ-sample
//! cloud. Errors (missing column, NaN, non-monotonic time, too little slip or excitation) are
//! reported with their cause and a non-zero exit status; the JSON is written to a temporary
//! file and renamed only on success, so no partial JSON is ever left behind.
//! Exit status: 0 success, 1 estimation/data error, 2 usage error.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use dct::estimation::filters::OfflineDerivative;
use dct::estimation::log::Log;
use dct::estimation::offline::{estimate_log, Hold, OfflineConfig, OfflineResult, Signals};
use dct::estimation::online::{replay, OnlineConfig, Replay, WindowEnd};
use dct::estimation::stribeck::log_space;
use serde_json::{json, Value};

const USAGE: &str = "usage: dct-estimate LOG.csv --clutch 1|2 [--json OUT.json] [--w-in W] \
                     [--derivative auto|sg|butter] [--sg-window N] [--online] \
                     [--j-e-scale X] [--t-e-scale X] [--road-load-scale X] [--nominal-j-e] \
                     [--s-min S]";

struct Args {
    log: PathBuf,
    clutch: u8,
    json: Option<PathBuf>,
    w_in: f64,
    derivative: Option<OfflineDerivative>,
    online: bool,
    /// E14 model errors in the estimator's nominal model: J_e, T̂_e, road load (c_rr, ρC_dA)
    j_e_scale: f64,
    t_e_scale: f64,
    road_load_scale: f64,
    /// hold J_e at the nominal value (no joint inertia estimate)
    nominal_j_e: bool,
    /// the gates' minimum slip |Δω| > s_min [rad/s] (§3.7 item 1)
    s_min: f64,
}

fn parse_args(argv: &[String]) -> Result<Args, String> {
    let mut log = None;
    let mut clutch = None;
    let mut json = None;
    let mut w_in = 1.0;
    let mut deriv = "auto".to_string();
    let mut sg_window: Option<usize> = None;
    let mut online = false;
    let mut nominal_j_e = false;
    let mut scales = [1.0_f64; 3];
    let mut s_min = OfflineConfig::new(1).s_min;
    let mut it = argv.iter();
    while let Some(a) = it.next() {
        let mut val = |name: &str| {
            it.next()
                .cloned()
                .ok_or_else(|| format!("{name} needs a value"))
        };
        match a.as_str() {
            "--clutch" => {
                let v = val("--clutch")?;
                clutch = Some(match v.as_str() {
                    "1" => 1,
                    "2" => 2,
                    _ => return Err(format!("--clutch must be 1 or 2, got `{v}`")),
                });
            }
            "--json" => json = Some(PathBuf::from(val("--json")?)),
            "--w-in" => {
                let v = val("--w-in")?;
                w_in = v
                    .parse::<f64>()
                    .map_err(|_| format!("--w-in: not a number: `{v}`"))?;
                if !(0.0..=1.0).contains(&w_in) {
                    return Err(format!("--w-in must be in [0, 1], got {w_in}"));
                }
            }
            "--derivative" => deriv = val("--derivative")?,
            "--sg-window" => {
                if deriv == "auto" {
                    deriv = "sg".into();
                }
                let v = val("--sg-window")?;
                sg_window = Some(
                    v.parse::<usize>()
                        .map_err(|_| format!("--sg-window: not an integer: `{v}`"))?,
                );
            }
            "--online" => online = true,
            "--s-min" => {
                let v = val("--s-min")?;
                s_min = v
                    .parse::<f64>()
                    .map_err(|_| format!("--s-min: not a number: `{v}`"))?;
                if !(s_min.is_finite() && s_min >= 0.0) {
                    return Err(format!("--s-min must be >= 0 rad/s, got {s_min}"));
                }
            }
            "--nominal-j-e" => nominal_j_e = true,
            o @ ("--j-e-scale" | "--t-e-scale" | "--road-load-scale") => {
                let v = val(o)?;
                let x = v
                    .parse::<f64>()
                    .map_err(|_| format!("{o}: not a number: `{v}`"))?;
                if !(x.is_finite() && x > 0.0) {
                    return Err(format!("{o} must be > 0, got {x}"));
                }
                let k = match o {
                    "--j-e-scale" => 0,
                    "--t-e-scale" => 1,
                    _ => 2,
                };
                scales[k] = x;
            }
            "-h" | "--help" => return Err(String::new()),
            s if s.starts_with("--") => return Err(format!("unknown option `{s}`")),
            s => {
                if log.replace(PathBuf::from(s)).is_some() {
                    return Err("more than one log file given".into());
                }
            }
        }
    }
    let derivative = match deriv.as_str() {
        "auto" => None,
        "sg" => match sg_window {
            Some(w) if w % 2 == 0 || w < 5 => {
                return Err(format!("--sg-window must be odd and >= 5, got {w}"))
            }
            Some(w) => Some(OfflineDerivative::SavitzkyGolay {
                window: w,
                order: 3,
            }),
            None => Some(OfflineDerivative::default()),
        },
        "butter" => Some(OfflineDerivative::Butterworth { fc: 25.0 }),
        d => {
            return Err(format!(
                "--derivative must be auto, sg or butter, got `{d}`"
            ))
        }
    };
    Ok(Args {
        log: log.ok_or("no log file given")?,
        clutch: clutch.ok_or("--clutch 1|2 is required")?,
        json,
        w_in,
        derivative,
        online,
        j_e_scale: scales[0],
        t_e_scale: scales[1],
        road_load_scale: scales[2],
        nominal_j_e,
        s_min,
    })
}

fn num(x: f64) -> Value {
    // NaN/inf (unidentified) become null
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

fn to_json(r: &OfflineResult, args: &Args) -> Value {
    let p = r.params;
    let se = r.std_err;
    let curve: Vec<Value> = r
        .mu_vs_slip
        .iter()
        .map(|&(s, m)| json!([num(s), num(m)]))
        .collect();
    let mu_samples: Vec<Value> = r
        .samples
        .iter()
        .zip(&r.sample_times)
        .zip(&r.sample_factor)
        .map(|((x, &t), &ft)| {
            // μ sample at the sample's own (estimated) surface temperature
            let mu = (x.y - p.kappa_v * x.g * x.s) / x.f * ft;
            json!([num(t), num(x.s), num(mu), num(x.y)])
        })
        .collect();
    json!({
        "tool": "dct-estimate",
        "log": args.log.display().to_string(),
        "clutch": r.clutch,
        "accepted": r.pe.accepted(),
        "parameters": {
            "mu_s": num(p.mu_s), "mu_k": num(p.mu_k), "w_st": num(p.w_st), "delta": num(p.delta),
            "mu_v": num(p.mu_v), "b_v": num(r.b_v), "kappa_v": num(p.kappa_v)
        },
        "std_errors": {
            "mu_s": num(se[1]), "mu_k": num(se[0]), "w_st": num(se[4]), "delta": num(se[5]),
            "mu_v": num(se[2]), "b_v": num(r.b_v_se), "kappa_v": num(se[3])
        },
        "units": {"w_st": "rad/s", "mu_v": "s/rad", "b_v": "N.m.s/rad", "slip": "rad/s", "torque": "N.m"},
        "t_surf_est_mean": num(r.t_surf_mean),
        "parameters_at_T_ref": {
            "mu_s": num(r.fit.params.mu_s), "mu_k": num(r.fit.params.mu_k), "mu_v": num(r.fit.params.mu_v),
            "k_T": num(dct::estimation::friction_model::ClutchNominal::for_clutch(r.clutch).map_or(f64::NAN, |c| c.k_t)),
            "T_ref": num(dct::estimation::friction_model::ClutchNominal::for_clutch(r.clutch).map_or(f64::NAN, |c| c.t_ref))
        },
        "engine_inertia": {
            "estimated": r.fit.extra.is_some(), "j_e": num(r.j_e.0), "j_e_se": num(r.j_e.1),
            "units": "kg.m^2"
        },
        "reduced": r.fit.reduced || !r.held.is_empty(),
        "model": if r.held.is_empty() { "full" } else { "reduced" },
        "held_parameters": r.held.iter().map(|h| match h.hold {
            Hold::Prior(v) => json!({"parameter": h.name, "held_at_prior": num(v), "reason": h.reason}),
            Hold::ViscousPass(v) => json!({"parameter": h.name, "held_at_viscous_pass": num(v), "reason": h.reason}),
            Hold::TiedToMuK(q) => json!({"parameter": h.name, "tied_to_mu_k": num(q), "reason": h.reason}),
        }).collect::<Vec<_>>(),
        "kappa_v_held": r.kappa_v_held,
        "n_samples": r.samples.len(),
        "windows": r.windows.iter().map(|w| json!({"t_start": num(w.t_start), "t_end": num(w.t_end), "samples": w.samples})).collect::<Vec<_>>(),
        "quality": {
            "resid_rms": num(r.fit.resid_rms),
            "resid_rel": num(r.pe.resid_rel),
            "cond": num(r.pe.cond),
            "lambda_min": num(r.pe.lambda_min),
            "slip_range": [num(r.pe.coverage.s_min_obs), num(r.pe.coverage.s_max_obs)],
            "slip_bin_edges": r.pe.coverage.edges.iter().map(|&e| num(e)).collect::<Vec<_>>(),
            "slip_bin_counts": r.pe.coverage.counts,
            "f_variation": num(r.pe.coverage.f_variation),
            "grid_best": [num(r.fit.grid_best.0), num(r.fit.grid_best.1)],
            "lm_iterations": r.fit.lm_iterations
        },
        "viscous_pass": {
            "kappa_v": r.kappa_v_squeeze.map_or(Value::Null, |k| num(k.0)),
            "kappa_v_se": r.kappa_v_squeeze.map_or(Value::Null, |k| num(k.1)),
            "n_samples": r.n_squeeze
        },
        "mu_vs_slip": curve,
        "mu_samples_columns": ["time", "slip", "mu", "y"],
        "mu_samples": mu_samples,
        "config": {"w_in": r.w_in, "derivative": format!("{:?}", r.derivative), "speed_noise_rad_per_s": num(r.speed_noise)},
        "notes": r.notes
    })
}

fn summary(r: &OfflineResult) -> String {
    let p = r.params;
    let se = r.std_err;
    let mut s = String::new();
    s += &format!(
        "clutch K{}: {} contact samples in {} window(s)",
        r.clutch,
        r.samples.len(),
        r.windows.len()
    );
    for w in &r.windows {
        s += &format!(" [{:.3}-{:.3} s, {}]", w.t_start, w.t_end, w.samples);
    }
    s += "\n";
    s += &format!(
        "  (friction at the mean estimated surface temperature {:.1} degC)\n",
        r.t_surf_mean - 273.15
    );
    // a held parameter: its value and how it is held instead of a standard error
    let held = |name: &str| {
        r.held
            .iter()
            .find(|h| h.name == name)
            .map(|h| match h.hold {
                Hold::Prior(_) => " (held at the prior)".to_string(),
                Hold::ViscousPass(_) => " (held at the viscous pass)".to_string(),
                Hold::TiedToMuK(q) => format!(" (tied to mu_k, ratio {q:.4})"),
            })
    };
    let line = |name: &str, v: String, e: String, unit: &str| match held(name) {
        Some(h) => format!("  {name:<7} = {v}{unit}{h}\n"),
        None => format!("  {name:<7} = {v} ± {e}{unit}\n"),
    };
    if !r.held.is_empty() {
        s += "  reduced model (§3.6): the data do not determine every Stribeck parameter\n";
    }
    let fixed = |x: f64, d: usize| format!("{x:.d$}");
    for (name, v, e, unit) in [
        ("mu_s", fixed(p.mu_s, 5), fixed(se[1], 5), ""),
        ("mu_k", fixed(p.mu_k, 5), fixed(se[0], 5), ""),
        ("w_st", fixed(p.w_st, 3), fixed(se[4], 3), " rad/s"),
        ("delta", fixed(p.delta, 3), fixed(se[5], 3), ""),
    ] {
        s += &line(name, v, e, unit);
    }
    if r.fit.reduced {
        s += "  mu_v    = 0 (reduced model: mu_v not separable)\n";
    } else {
        s += &line(
            "mu_v",
            format!("{:.3e}", p.mu_v),
            format!("{:.3e}", se[2]),
            " s/rad",
        );
    }
    s += &format!(
        "  b_v     = {:.4} ± {:.4} N.m.s/rad (kappa_v = {:.3}{})\n",
        r.b_v,
        r.b_v_se,
        p.kappa_v,
        if r.kappa_v_held { ", held" } else { "" }
    );
    s += &format!(
        "  slip {:.2}..{:.2} rad/s, bins {:?}, residual {:.2} N.m ({:.2} % of mean |y|), cond {:.3e}, lambda_min {:.3e}\n",
        r.pe.coverage.s_min_obs,
        r.pe.coverage.s_max_obs,
        r.pe.coverage.counts,
        r.fit.resid_rms,
        r.pe.resid_rel * 100.0,
        r.pe.cond,
        r.pe.lambda_min
    );
    s += &format!(
        "  derivative {:?} (engine-speed noise {:.3} rad/s)\n",
        r.derivative, r.speed_noise
    );
    for n in &r.notes {
        s += &format!("  note: {n}\n");
    }
    s
}

fn write_atomic(path: &Path, text: &str) -> std::io::Result<()> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out.json".into());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let res = std::fs::write(&tmp, text).and_then(|_| std::fs::rename(&tmp, path));
    if res.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    res
}

fn online_json(r: &Replay, last: &WindowEnd, args: &Args) -> Value {
    let c = &last.estimate;
    let p = c.theta_now();
    let [lo, hi] = c.slip_range;
    let curve: Vec<Value> = log_space(lo, hi, 50)
        .into_iter()
        .map(|s| json!([num(s), num(p.mu(s))]))
        .collect();
    let trace: Vec<Value> = r
        .windows
        .iter()
        .map(|w| {
            let q = w.estimate.theta_now();
            json!({"t": num(w.t), "mu_s": num(q.mu_s), "mu_k": num(q.mu_k), "mu_v": num(q.mu_v),
                   "kappa_v": num(q.kappa_v), "valid": w.estimate.valid, "updates": w.estimate.updates,
                   "cond": num(w.estimate.cond), "t_surf_est": num(w.estimate.t_surf),
                   "reduced": {"mu_s": w.estimate.reduced[0], "mu_v": w.estimate.reduced[1]}})
        })
        .collect();
    json!({
        "tool": "dct-estimate",
        "mode": "online",
        "log": args.log.display().to_string(),
        "clutch": args.clutch,
        "accepted": c.valid,
        "t_estimate": num(last.t),
        "parameters": {
            "mu_s": num(p.mu_s), "mu_k": num(p.mu_k), "w_st": num(p.w_st), "delta": num(p.delta),
            "mu_v": num(p.mu_v), "kappa_v": num(p.kappa_v)
        },
        "held_shape": true,
        "reduced": {"mu_s": c.reduced[0], "mu_v": c.reduced[1]},
        "t_surf_est": num(c.t_surf),
        "n_samples": c.updates,
        "quality": {"cond": num(c.cond), "slip_range": [num(lo), num(hi)]},
        "mu_vs_slip": curve,
        "windows": trace
    })
}

fn run_online(log: &Log, args: &Args) -> ExitCode {
    let fail = |e: &dyn std::fmt::Display| {
        eprintln!("dct-estimate: {}: {e}", args.log.display());
        ExitCode::from(1)
    };
    let sig = match Signals::from_log(log, false) {
        Ok(s) => s,
        Err(e) => return fail(&e),
    };
    let cfg = OnlineConfig {
        s_min: args.s_min,
        ..OnlineConfig::default()
    };
    let r = match replay(&sig, args.clutch, cfg, 20.0) {
        Ok(r) => r,
        Err(e) => return fail(&e),
    };
    let Some(last) = r.last else {
        return fail(&format!(
            "online: no engagement window of clutch {}",
            args.clutch
        ));
    };
    if !last.estimate.valid {
        return fail(&format!(
            "online: the estimate after the last window ({:.3} s) is not accepted by the \
             excitation checks (cond {:.3e}, slip {:.2}..{:.2} rad/s, {} samples)",
            last.t,
            last.estimate.cond,
            last.estimate.slip_range[0],
            last.estimate.slip_range[1],
            last.estimate.updates
        ));
    }
    let p = last.estimate.theta_now();
    println!(
        "clutch K{} (online, {} windows, {} samples; shape held): mu_s = {:.5}, mu_k = {:.5}, \
         mu_v = {:.3e} s/rad, kappa_v = {:.3} at {:.1} degC (t = {:.3} s)",
        args.clutch,
        r.windows.len(),
        last.estimate.updates,
        p.mu_s,
        p.mu_k,
        p.mu_v,
        p.kappa_v,
        last.estimate.t_surf - 273.15,
        last.t
    );
    // the §3.6 model of the last window and why (the rules of OnlineConfig)
    let why = [
        format!(
            "mu_s: fewer than {} samples in the Stribeck region (s/w_st)^delta <= 3",
            cfg.stribeck_min_samples
        ),
        format!(
            "mu_v: its F.s column explained by the others (variance inflation > {})",
            cfg.vif_max
        ),
    ];
    let tied: Vec<usize> = (0..2).filter(|&i| last.estimate.reduced[i]).collect();
    if !tied.is_empty() {
        println!(
            "  reduced model in the last window: {} moved with mu_k (not determined by it: {})",
            tied.iter()
                .map(|&i| ["mu_s", "mu_v"][i])
                .collect::<Vec<_>>()
                .join(", "),
            tied.iter()
                .map(|&i| why[i].as_str())
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    println!(
        "  w_st, delta held at theta_nom (the online estimator holds the shape); {} of {} \
         windows accepted",
        r.windows.iter().filter(|w| w.estimate.valid).count(),
        r.windows.len()
    );
    if let Some(out) = &args.json {
        let text = match serde_json::to_string_pretty(&online_json(&r, &last, args)) {
            Ok(t) => t,
            Err(e) => return fail(&e),
        };
        if let Err(e) = write_atomic(out, &text) {
            eprintln!("dct-estimate: cannot write {}: {e}", out.display());
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let args = match parse_args(&argv) {
        Ok(a) => a,
        Err(m) => {
            if !m.is_empty() {
                eprintln!("dct-estimate: {m}");
            }
            eprintln!("{USAGE}");
            return ExitCode::from(2);
        }
    };
    let log = match Log::read(&args.log) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("dct-estimate: {}: {e}", args.log.display());
            return ExitCode::from(1);
        }
    };
    if args.online {
        return run_online(&log, &args);
    }
    let mut cfg = OfflineConfig::new(args.clutch);
    cfg.w_in = args.w_in;
    cfg.s_min = args.s_min;
    cfg.derivative = args.derivative;
    cfg.driveline.j_e *= args.j_e_scale;
    cfg.t_e_gain = args.t_e_scale;
    cfg.estimate_j_e = !args.nominal_j_e;
    cfg.driveline.c_rr *= args.road_load_scale;
    cfg.driveline.rho_cd_a *= args.road_load_scale;
    let r = match estimate_log(&log, &cfg) {
        Ok(r) => r,
        Err(e) => {
            eprintln!("dct-estimate: {}: {e}", args.log.display());
            return ExitCode::from(1);
        }
    };
    print!("{}", summary(&r));
    if let Some(out) = &args.json {
        let text = match serde_json::to_string_pretty(&to_json(&r, &args)) {
            Ok(t) => t,
            Err(e) => {
                eprintln!("dct-estimate: JSON encoding failed: {e}");
                return ExitCode::from(1);
            }
        };
        if let Err(e) = write_atomic(out, &text) {
            eprintln!("dct-estimate: cannot write {}: {e}", out.display());
            return ExitCode::from(1);
        }
    }
    ExitCode::SUCCESS
}
