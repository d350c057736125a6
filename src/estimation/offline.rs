//! Offline (batch) friction estimation from a logged run — estimation-and-control.md §3.7,
//! using §3.3 (torque), §3.4 (filters), §3.5 (film model), §3.6 (regression), §3.9 (gating).
//!
//! Pipeline for clutch k (j = the other clutch):
//! 1. `T̂_e` causal from `eng_p_man`, `eng_speed`, `eng_spark_adv` (nominal engine model,
//!    [`super::torque`]); `T_pump` from `hyd_p_line`.
//! 2. Film models of both clutches run causally on the measured pressures ([`FilmModel`]).
//! 3. The log is cut into **slip segments** of clutch k (`|Δω_k| > 0.5 rad/s`, one sign):
//!    the speeds are differentiated and every other column smoothed by the same zero-phase
//!    filter *within* each segment, so the acceleration step at a lock-up is not smeared
//!    into the slipping samples.
//! 4. `y = w_in y_in + (1 − w_in) y_out`; default `w_in = 1` [R: the spec's 0.7 assumes a hub
//!    side of similar quality; in this plant the hub side sees the half-shaft compliance and tyre
//!    dynamics (≈ 140 N·m RMS error in a launch vs ≈ 0.1 N·m for the drum side), so the
//!    inverse-variance rule of §3.3 gives `w_in ≈ 1`].
//! 5. Gating (§3.7 item 1): `P_k > P_kp,k + ΔP_min` (0.3 bar), `|Δω_k| > 1 rad/s`,
//!    `P_j < P_kp,j + ΔP_min` [R: the spec says `P_j < P_kp,j`; the measured pressure of a
//!    draining pack sits at its kiss point (K2: 0.96–0.99 bar vs `P_kp` = 0.95 bar after a 2→3
//!    release), which would exclude every upshift window; any residual contact torque of j is
//!    subtracted through its film model], film in the contact regime, (hub side only: gear
//!    engaged, from the speed ratio), runs ≥ 100 ms.
//! 6. Viscous pass on squeeze-regime samples (`κ_v`), Stribeck fit ([`stribeck::fit`]) on the
//!    contact samples, PE acceptance ([`excitation::check`]).
//! 7. With [`OfflineConfig::estimate_j_e`] the fit carries one more linear term, the engine
//!    inertia error `ΔJ_e` on the acceleration column (corrected for the derivative's noise,
//!    [`FitConfig::extra_eiv`]); it is kept where the joint regressor passes PE and `ΔJ_e` is
//!    significant, else the estimate is repeated with the nominal `J_e` ([`estimate`]).
//! 8. Where the data do not determine every Stribeck parameter (the slip coverage of §3.9
//!    item 1 fails, fewer than `stribeck_min_samples` samples in the Stribeck region of the
//!    prior, a parameter on its bound, the full model's PE checks fail), the §3.6 reduced
//!    model on the identifiable subset ([`HeldParam`]): ω_st, δ held at
//!    [`OfflineConfig::prior`], μ_s / μ_v tied to μ_k at the prior's ratios where the data
//!    give nothing on them, then further ties (μ_v, μ_s, κ_v) while the model fails its
//!    checks; the reduced model's coverage is one filled slip bin ([`PeConfig::for_reduced`]).
//!    Refused only when even the μ_k-only model fails. [R: ordinary launches that lock up from
//!    15-50 rad/s of slip were refused ("w_st on the bounds of the fit"), so an ordinary drive
//!    gave no estimate at all; the held fit's curve is within 1.5 % of the truth over the
//!    slip it saw (issue 16 item 5).]

use super::excitation::{self, PeConfig, PeReport};
use super::filters::OfflineDerivative;
use super::friction_model::{oil_viscosity, ClutchNominal, FilmModel, Regime, ThermalModel};
use super::log::Log;
use super::stribeck::{self, log_space, FitConfig, FitResult, FrictionSample, StribeckParams};
use super::torque::{
    y_drum, y_fused, y_hub, DrivelineNominal, EngineNominal, EngineTorqueEstimator,
};
use super::{batch, EstimError};

/// Offline estimator configuration (defaults from §3).
#[derive(Debug, Clone, PartialEq)]
pub struct OfflineConfig {
    /// clutch to estimate (1 or 2)
    pub clutch: u8,
    /// drum-side weight `w_in` of the fused torque
    pub w_in: f64,
    /// derivative method; `None` = automatic ([`auto_derivative`]): cubic Savitzky–Golay with
    /// the window `N = N_min + k_N σ̂` (odd, ≤ `N_max`) from the measured engine-speed noise σ̂
    pub derivative: Option<OfflineDerivative>,
    /// automatic window: `N_min` (noise-free), slope `k_N` [samples per rad/s], `N_max`
    /// [R, replaces the fixed 31 of §3.4: the window smears the lock-up, where the slip falls
    /// at 200–550 rad/s², over `N h` × slip rate ≈ 8 rad/s of slip at N = 31 — the size of
    /// ω_st — which biased ω_st by +60 % on the aged set; at the E4 noise (σ = 0.5 rad/s) 31
    /// samples leave ≈ 25 rad/s² RMS acceleration noise and μ_s errors up to −40 % on single
    /// seeds. N = 11 noise-free and 55 at the E4 noise (σ̂ = 0.507 rad/s with the 1 rpm
    /// quantization) keep both within the §6.4 tolerances: the earlier 11 + 80 σ̂ capped at 51
    /// sat on the edge (E4 seeds 1-10: μ_s worst −10.4 %; 20 further seeds 11-30: μ_s 10.2 %,
    /// μ_k 5.4 %), N = 55 gives 6.8 % on seeds 1-10 and 6.6 % / 3.9 % on seeds 11-30, and
    /// N = 53-63 all stay inside on seeds 1-10 (μ_s worst 6.8-8.4 %, μ_v median ≤ 3.9e-5)]
    pub window_min: usize,
    pub window_per_noise: f64,
    pub window_max: usize,
    /// pressure margin above the kiss point [Pa]
    pub dp_min: f64,
    /// minimum slip [rad/s]
    pub s_min: f64,
    /// minimum window length [s]
    pub min_window: f64,
    /// slip magnitude that ends a slip segment [rad/s]
    pub segment_slip: f64,
    /// spark advance [deg] when the log has no `eng_spark_adv` (the plant's start value)
    pub spark_default: f64,
    pub fit: FitConfig,
    pub pe: PeConfig,
    pub engine: EngineNominal,
    pub driveline: DrivelineNominal,
    /// nominal friction of the *other* (open) clutch, for its drag
    pub theta_other: StribeckParams,
    /// points of `mu_vs_slip`
    pub n_curve: usize,
    /// multiplicative error of the engine torque estimate `T̂_e` (1 = none; E14 model-error
    /// sensitivity: 0.95 / 1.05)
    pub t_e_gain: f64,
    /// fit the engine-inertia error `ΔJ_e` jointly with the friction (the extra linear term of
    /// [`stribeck::fit`], regressor `w_in dω̂_e/dt` sign-corrected) [R, beyond §3.3, which
    /// takes the nominal `J_e`: an inertia error biases `y` by `ΔJ_e dω̂_e/dt`, up to ~56 % of
    /// the clutch torque in a 2→3 inertia phase, correlated with the slip sweep; the launch
    /// (engine accelerating) and the upshift (decelerating) separate it from the friction
    /// terms]. `false`: the nominal `J_e` as §3.3 writes. The correction is kept only where it
    /// is significant ([`Self::j_e_t_min`]); else the nominal `J_e` is used and a note says so
    pub estimate_j_e: bool,
    /// significance of the inertia correction: `|ΔJ_e| ≥ t_min σ_eff`, with `σ_eff` the
    /// standard error inflated by the residuals' serial correlation
    /// ([`batch::variance_inflation`]) [R: 3; measured |t| ≤ 0.82 on the ten E4 noise seeds
    /// and 2.6 on the clean E3 logs (ΔJ_e −0.07 %), ≈ 400 with a 10 % inertia error]
    pub j_e_t_min: f64,
    /// the prior (nominal) friction whose shape the §3.6 reduced model holds and whose
    /// ratios μ_s/μ_k, μ_v/μ_k it ties ([`HeldParam`]); `θ_nom` of the controller
    pub prior: StribeckParams,
    /// the full model is tried only with at least this many samples in the Stribeck region
    /// `(s/ω_st)^δ ≤ 3` of the prior (`E ≥ e⁻³`; §3.9 asks 20 samples per slip bin, the online
    /// estimator's `stribeck_min_samples` is the same rule); with fewer, μ_s is tied to μ_k
    pub stribeck_min_samples: usize,
}

impl OfflineConfig {
    pub fn new(clutch: u8) -> Self {
        OfflineConfig {
            clutch,
            w_in: 1.0,
            derivative: None,
            window_min: 11,
            window_per_noise: 86.0,
            window_max: 61,
            dp_min: 0.3e5,
            s_min: 1.0,
            min_window: 0.1,
            segment_slip: 0.5,
            spark_default: 20.0,
            fit: FitConfig::default(),
            pe: PeConfig::default(),
            engine: EngineNominal::default(),
            driveline: DrivelineNominal::default(),
            theta_other: StribeckParams::healthy(),
            n_curve: 50,
            t_e_gain: 1.0,
            estimate_j_e: true,
            j_e_t_min: 3.0,
            prior: StribeckParams::healthy(),
            stribeck_min_samples: 20,
        }
    }
}

/// The sensor signals the estimator reads (interface names).
#[derive(Debug, Clone, PartialEq)]
pub struct Signals {
    pub t: Vec<f64>,
    /// sample period [s]
    pub h: f64,
    pub w_e: Vec<f64>,
    pub w_1: Vec<f64>,
    pub w_2: Vec<f64>,
    pub p_1: Vec<f64>,
    pub p_2: Vec<f64>,
    pub p_line: Vec<f64>,
    pub p_man: Vec<f64>,
    pub t_oil: Vec<f64>,
    /// `eng_spark_adv` if logged
    pub spark: Option<Vec<f64>>,
    /// `dct_w_diff` (needed only for the hub side, `w_in < 1`)
    pub w_d: Option<Vec<f64>>,
}

/// Columns always required.
pub const REQUIRED: [&str; 9] = [
    "eng_speed",
    "dct_w_in1",
    "dct_w_in2",
    "hyd_p_c1",
    "hyd_p_c2",
    "hyd_p_line",
    "eng_p_man",
    "oil_T",
    "time",
];

impl Signals {
    /// Reads the signals from a log; `need_hub` makes `dct_w_diff` required.
    pub fn from_log(log: &Log, need_hub: bool) -> Result<Self, EstimError> {
        for c in REQUIRED {
            if !log.has(c) {
                return Err(EstimError::MissingColumn(c.to_string()));
            }
        }
        if need_hub && !log.has("dct_w_diff") {
            return Err(EstimError::MissingColumn(
                "dct_w_diff (needed for the hub side, w_in < 1)".into(),
            ));
        }
        let (t, h) = log.time()?;
        Ok(Signals {
            t,
            h,
            w_e: log.column("eng_speed")?,
            w_1: log.column("dct_w_in1")?,
            w_2: log.column("dct_w_in2")?,
            p_1: log.column("hyd_p_c1")?,
            p_2: log.column("hyd_p_c2")?,
            p_line: log.column("hyd_p_line")?,
            p_man: log.column("eng_p_man")?,
            t_oil: log.column("oil_T")?,
            spark: log.optional_column("eng_spark_adv")?,
            w_d: if need_hub {
                Some(log.column("dct_w_diff")?)
            } else {
                None
            },
        })
    }
}

/// One accepted engagement window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    pub t_start: f64,
    pub t_end: f64,
    pub samples: usize,
}

/// Sample counts per gating reason (diagnostics for "too little data" errors).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GateStats {
    pub total: usize,
    pub in_slip_segments: usize,
    pub pressure_ok: usize,
    pub slip_ok: usize,
    pub other_released: usize,
    pub contact: usize,
    pub gated: usize,
    pub in_long_windows: usize,
}

/// Offline estimation result.
#[derive(Debug, Clone, PartialEq)]
pub struct OfflineResult {
    pub clutch: u8,
    /// the fitted friction at the mean estimated surface temperature `t_surf_mean` (what a
    /// static model at that temperature should use; `fit.params` are at `T_ref`)
    pub params: StribeckParams,
    /// 1-σ standard errors of `params` (`[μ_k, μ_s, μ_v, κ_v, ω_st, δ]`)
    pub std_err: [f64; 6],
    /// mean estimated surface temperature of the contact samples [K]
    pub t_surf_mean: f64,
    /// temperature factor `1 + k_T (T̂_s − T_ref)` per contact sample
    pub sample_factor: Vec<f64>,
    pub fit: FitResult,
    pub pe: PeReport,
    /// viscous pass `(κ_v, se)` and its sample count
    pub kappa_v_squeeze: Option<(f64, f64)>,
    pub n_squeeze: usize,
    /// the fit held κ_v at the viscous-pass value
    pub kappa_v_held: bool,
    /// `b_v = κ_v · mean(g)` over the contact samples and its standard error [N·m·s/rad]
    pub b_v: f64,
    pub b_v_se: f64,
    pub windows: Vec<Window>,
    pub samples: Vec<FrictionSample>,
    pub sample_times: Vec<f64>,
    pub mu_vs_slip: Vec<(f64, f64)>,
    pub gate: GateStats,
    pub w_in: f64,
    /// the engine inertia used: `(Ĵ_e, 1-σ)` when estimated (`estimate_j_e`), else the nominal
    /// value and NaN [kg·m²]
    pub j_e: (f64, f64),
    /// the derivative method used and the measured engine-speed noise level [rad/s]
    pub derivative: OfflineDerivative,
    pub speed_noise: f64,
    /// the parameters the data did not determine (§3.6 reduced model; empty: the full model)
    pub held: Vec<HeldParam>,
    pub notes: Vec<String>,
}

/// Why a free fit's μ_k is not determined apart from its Stribeck term, if it is not: fewer
/// than `min` samples where the fitted term has decayed to e⁻³ of its height,
/// (s/ω̂_st)^δ̂ ≥ 3 — the data's own analogue of the prior's Stribeck-region check. (An
/// ordinary drive above 15 rad/s, on a build with the feedforward's shear at the surface
/// temperature: ω̂_st 76 rad/s, its decay from 229 rad/s with no sample there, μ_k −11.7 %
/// extrapolated while the curve over the data was within 1.9 %.)
fn undecayed_gap(samples: &[FrictionSample], p: &StribeckParams, min: usize) -> Option<String> {
    let s_dec = p.w_st * 3f64.powf(1.0 / p.delta);
    let n = samples.iter().filter(|x| x.s >= s_dec).count();
    (n < min).then(|| {
        format!(
            "{n} samples where the free fit's Stribeck term has decayed, s >= {s_dec:.1} rad/s \
             ((s/w_st)^delta >= 3 at w_st {:.1} rad/s, delta {:.2}), need {min}: mu_k not \
             separable from it",
            p.w_st, p.delta
        )
    })
}

/// Runs of consecutive `true` as `[start, end)` index pairs.
fn runs(mask: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < mask.len() {
        if mask[i] {
            let s = i;
            while i < mask.len() && mask[i] {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

/// How a parameter the data do not determine is fixed (§3.6 reduced model).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Hold {
    /// held at the prior (nominal) value
    Prior(f64),
    /// κ_v held at the value of the viscous pass (squeeze-regime samples)
    ViscousPass(f64),
    /// tied to μ_k at the prior's ratio (`p = r μ_k`)
    TiedToMuK(f64),
}

/// A parameter of the reduced model that is not estimated, and why.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldParam {
    /// `w_st`, `delta`, `mu_s` or `mu_v`
    pub name: &'static str,
    pub hold: Hold,
    pub reason: String,
}

impl HeldParam {
    /// The note of the result.
    pub fn note(&self) -> String {
        match self.hold {
            Hold::Prior(v) => format!(
                "{} held at the prior {v} (not determined by the data: {})",
                self.name, self.reason
            ),
            Hold::ViscousPass(v) => format!(
                "{} held at the viscous-pass value {v:.4} (not determined by the data: {})",
                self.name, self.reason
            ),
            Hold::TiedToMuK(r) => format!(
                "{} tied to mu_k at the prior ratio {r:.4} (not determined by the data: {})",
                self.name, self.reason
            ),
        }
    }
}

/// The held parameters of the reduced model: the shape for `why` (the full model's gaps),
/// and each tied or held parameter for its own reason.
fn held_list(
    cfg: &OfflineConfig,
    why: &str,
    why_s: Option<String>,
    why_v: Option<String>,
    why_kv: Option<String>,
    kappa_v_squeeze: Option<(f64, f64)>,
) -> Vec<HeldParam> {
    let p = cfg.prior;
    let mut held = vec![
        HeldParam {
            name: "w_st",
            hold: Hold::Prior(p.w_st),
            reason: why.to_string(),
        },
        HeldParam {
            name: "delta",
            hold: Hold::Prior(p.delta),
            reason: why.to_string(),
        },
    ];
    let tied = [("mu_s", why_s, p.mu_s), ("mu_v", why_v, p.mu_v)];
    for (name, reason, v) in tied {
        if let Some(reason) = reason {
            held.push(HeldParam {
                name,
                hold: Hold::TiedToMuK(v / p.mu_k),
                reason,
            });
        }
    }
    if let Some(reason) = why_kv {
        held.push(HeldParam {
            name: "kappa_v",
            hold: kappa_v_squeeze.map_or(Hold::Prior(p.kappa_v), |kv| Hold::ViscousPass(kv.0)),
            reason,
        });
    }
    held
}

/// The contact samples and what every Stribeck fit of them shares.
struct Stage<'a> {
    cfg: &'a OfflineConfig,
    samples: &'a [FrictionSample],
    kappa_v_squeeze: Option<(f64, f64)>,
}

/// A fit and its checks on the samples.
struct Chosen {
    fit: FitResult,
    /// κ_v held at the viscous-pass value
    kappa_v_held: bool,
    /// the samples with the fitted engine inertia
    samples: Vec<FrictionSample>,
    j_e: (f64, f64),
    pe: PeReport,
    notes: Vec<String>,
}

impl Stage<'_> {
    /// The Stribeck fit of `fit_cfg` (κ_v estimated; held at the viscous-pass value if that
    /// fails). `pe` and `j_e` are filled by [`Stage::finish`].
    fn fit(&self, fit_cfg: &FitConfig) -> Result<Chosen, EstimError> {
        let mut notes = Vec::new();
        let mut kappa_v_held = false;
        let fit = match stribeck::fit(self.samples, fit_cfg) {
            Ok(f) => f,
            Err(e) => match self.kappa_v_squeeze {
                Some((kv, _)) => {
                    kappa_v_held = true;
                    notes.push(format!(
                        "joint fit failed ({e}); κ_v held at the viscous-pass value {kv:.3}"
                    ));
                    let fc2 = FitConfig {
                        kappa_v_fixed: Some(kv),
                        ..fit_cfg.clone()
                    };
                    stribeck::fit(self.samples, &fc2)?
                }
                None => return Err(e),
            },
        };
        if !fit.active[5] && fit_cfg.hold_shape.is_none() {
            notes.push(format!(
                "δ not determined by the data (the free fit ended on its bound); held at the \
                 grid value {}",
                fit.params.delta
            ));
        }
        Ok(Chosen {
            fit,
            kappa_v_held,
            samples: Vec::new(),
            j_e: (self.cfg.driveline.j_e, f64::NAN),
            pe: PeReport::default(),
            notes,
        })
    }

    /// The inertia correction (an error where it is not significant: the caller repeats the
    /// estimate with the nominal J_e) and the §3.9 checks of `pe` on the fitted columns.
    fn finish(&self, mut c: Chosen, pe: &PeConfig) -> Result<Chosen, EstimError> {
        let cfg = self.cfg;
        let fit = &c.fit;
        let mut samples = self.samples.to_vec();
        if let Some((dj, se)) = fit.extra {
            let resid: Vec<f64> = samples.iter().map(|x| x.y - fit.predict(x)).collect();
            // the standard error inflated by the residuals' serial correlation (the derivative
            // and smoothing windows make neighbouring residuals alike)
            let se_eff = se * batch::variance_inflation(&resid).sqrt();
            let significant = dj.abs() >= cfg.j_e_t_min * se_eff; // false for NaN
            if !significant {
                return Err(EstimError::Excitation(format!(
                    "the inertia correction ΔJ_e = {dj:.5} ± {se_eff:.5} kg.m^2 is not \
                     significant (|t| < {})",
                    cfg.j_e_t_min
                )));
            }
            for x in samples.iter_mut() {
                x.y -= dj * x.a;
            }
            c.notes.push(format!(
                "J_e estimated jointly: {:.5} ± {:.5} kg.m^2 (nominal {:.5})",
                cfg.driveline.j_e + dj,
                se_eff,
                cfg.driveline.j_e
            ));
            c.j_e = (cfg.driveline.j_e + dj, se_eff);
        }
        // PE on the final shape with the fitted columns
        let fp = fit.params;
        let cols: Vec<usize> = (0..4).filter(|&j| fit.active[j]).collect();
        let phi = stribeck::design_matrix(
            &samples,
            fp.w_st,
            fp.delta,
            &cols,
            fit.extra.is_some(),
            &fit.ties,
        );
        let (lmin, lmax, _) = batch::scaled_information_extremes(&phi)?;
        // item 3 applies only where μ_v and b_v are both estimated
        c.pe = excitation::check(
            &samples,
            lmin,
            lmax / lmin,
            fit.resid_rms,
            !fit.active[2],
            pe,
        );
        c.samples = samples;
        Ok(c)
    }
}

/// Per-segment smoothing/derivative of `x` over `[a, b)`.
fn seg_apply(
    d: &OfflineDerivative,
    x: &[f64],
    a: usize,
    b: usize,
    h: f64,
) -> Result<(Vec<f64>, Vec<f64>), EstimError> {
    d.apply(&x[a..b], h)
}

/// The automatic derivative filter for an engine-speed noise level `sigma` [rad/s]:
/// cubic Savitzky–Golay, window `N_min + k_N σ` rounded up to odd, at most `N_max`.
pub fn auto_derivative(sigma: f64, cfg: &OfflineConfig) -> OfflineDerivative {
    let n = (cfg.window_min as f64 + cfg.window_per_noise * sigma.max(0.0)).round() as usize;
    let n = n.clamp(cfg.window_min.max(5), cfg.window_max.max(5));
    let n = if n % 2 == 0 { n + 1 } else { n };
    OfflineDerivative::SavitzkyGolay {
        window: n,
        order: 3,
    }
}

/// Offline estimation for `cfg.clutch` from the signals. The surface-temperature model is
/// driven by the clutch power computed with the nominal friction first; the fit is then
/// repeated once with the power from the fitted friction (deterministic fixed-point step).
///
/// With [`OfflineConfig::estimate_j_e`] the inertia is estimated only where the data identify
/// it: if the joint fit is refused (the acceleration column not persistently exciting, its
/// noise dominating, a parameter on a bound), the estimate is repeated with the nominal `J_e`
/// and a note says why.
///
/// Where the data do not determine every Stribeck parameter (no low-slip samples, a short
/// slip range, a shape parameter on its bound) even with the nominal `J_e`, the §3.6 reduced
/// model is fitted ([`HeldParam`]: ω_st and δ held at [`OfflineConfig::prior`], μ_s and μ_v
/// tied to μ_k where needed) with the nominal `J_e` [R: a joint inertia term takes up what
/// the prior's shape misses (J_e +9 % on an aged launch whose slip ends at 20 rad/s, with μ_s
/// tied at the healthy ratio)]; the result's `held` and notes say which parameters were held
/// and why. The estimate is refused only when even μ_k is not determined.
pub fn estimate(sig: &Signals, cfg: &OfflineConfig) -> Result<OfflineResult, EstimError> {
    let nominal = OfflineConfig {
        estimate_j_e: false,
        ..cfg.clone()
    };
    let j_e_note = |r: &mut OfflineResult, why: &dyn std::fmt::Display| {
        r.notes.push(format!(
            "J_e held at the nominal {} kg.m^2 ({why})",
            cfg.driveline.j_e
        ));
    };
    let full = if cfg.estimate_j_e {
        match estimate_fixed_point(sig, cfg, false) {
            Ok(r) => return Ok(r),
            Err(e) => match estimate_fixed_point(sig, &nominal, false) {
                Ok(mut r) => {
                    j_e_note(&mut r, &format_args!("joint inertia fit: {e}"));
                    return Ok(r);
                }
                Err(e) => e,
            },
        }
    } else {
        match estimate_fixed_point(sig, cfg, false) {
            Ok(r) => return Ok(r),
            Err(e) => e,
        }
    };
    // errors in the data themselves, not in what they determine: no reduced model
    if !matches!(full, EstimError::Excitation(_)) {
        return Err(full);
    }
    let mut r = estimate_fixed_point(sig, &nominal, true)?;
    if cfg.estimate_j_e {
        j_e_note(&mut r, &"the reduced model does not estimate the inertia");
    }
    Ok(r)
}

fn estimate_fixed_point(
    sig: &Signals,
    cfg: &OfflineConfig,
    reduced: bool,
) -> Result<OfflineResult, EstimError> {
    let first = estimate_with(sig, cfg, cfg.theta_other, reduced)?;
    let theta = first.fit.params;
    match estimate_with(sig, cfg, theta, reduced) {
        Ok(second) => Ok(second),
        Err(_) => Ok(first),
    }
}

/// One estimate with the film and thermal models driven by `theta_k`; `reduced`: the §3.6
/// reduced model where the full one is not determined (else an error).
fn estimate_with(
    sig: &Signals,
    cfg: &OfflineConfig,
    theta_k: StribeckParams,
    reduced: bool,
) -> Result<OfflineResult, EstimError> {
    let speed_noise = super::filters::noise_sigma(&sig.w_e);
    let derivative = cfg
        .derivative
        .unwrap_or_else(|| auto_derivative(speed_noise, cfg));
    let k = cfg.clutch;
    let cl = [ClutchNominal::k1(), ClutchNominal::k2()];
    let (ik, ij) = match k {
        1 => (0usize, 1usize),
        2 => (1, 0),
        _ => {
            return Err(EstimError::Config(format!(
                "clutch must be 1 or 2, got {k}"
            )))
        }
    };
    if !(0.0..=1.0).contains(&cfg.w_in) {
        return Err(EstimError::Config(format!(
            "w_in = {} outside [0, 1]",
            cfg.w_in
        )));
    }
    let n = sig.t.len();
    let lens = [
        sig.w_e.len(),
        sig.w_1.len(),
        sig.w_2.len(),
        sig.p_1.len(),
        sig.p_2.len(),
        sig.p_line.len(),
        sig.p_man.len(),
        sig.t_oil.len(),
        sig.spark.as_ref().map_or(n, Vec::len),
        sig.w_d.as_ref().map_or(n, Vec::len),
    ];
    if lens.iter().any(|&l| l != n) {
        return Err(EstimError::Config(format!(
            "signal lengths differ from the time column ({n}): {lens:?}"
        )));
    }
    let win = match derivative {
        OfflineDerivative::SavitzkyGolay { window, .. } => window,
        OfflineDerivative::Butterworth { .. } => 9,
    };
    if n < win.max(10) {
        return Err(EstimError::TooFewSamples {
            needed: win.max(10),
            got: n,
            what: "log rows".into(),
        });
    }
    let h = sig.h;
    let p = [&sig.p_1, &sig.p_2];
    let w_s = [&sig.w_1, &sig.w_2];
    let mut notes = Vec::new();
    if sig.spark.is_none() {
        notes.push(format!(
            "no eng_spark_adv column: spark advance taken as {} deg",
            cfg.spark_default
        ));
    }

    // 1. engine torque minus pump load (causal)
    let mut te_est = EngineTorqueEstimator::new(cfg.engine);
    let mut t_drive = vec![0.0; n];
    for i in 0..n {
        let spark = sig.spark.as_ref().map_or(cfg.spark_default, |s| s[i]);
        let te = te_est.update(sig.p_man[i], sig.w_e[i], spark, h);
        t_drive[i] = cfg.t_e_gain * te - cfg.engine.pump_torque(sig.p_line[i], sig.w_e[i]);
    }
    // 2. film and surface-temperature models (causal), on the pressures smoothed by the same
    //    zero-phase filter (offline only: sensor noise would make the regime flicker)
    let p_sm = [derivative.smooth(p[0], h)?, derivative.smooth(p[1], h)?];
    let mut fc = [vec![0.0; n], vec![0.0; n]];
    let mut regime = [vec![Regime::Squeeze; n], vec![Regime::Squeeze; n]];
    let mut hh = [vec![0.0; n], vec![0.0; n]];
    let mut mu_oil_s = [vec![0.0; n], vec![0.0; n]];
    let mut t_surf = [vec![0.0; n], vec![0.0; n]];
    for c in 0..2 {
        let theta = if c == ik { theta_k } else { cfg.theta_other };
        let mut film = FilmModel::new(cl[c]);
        let mut thermal = ThermalModel::new(cl[c], sig.t_oil[0]);
        for i in 0..n {
            let t_s = thermal.temps[0];
            let o = film.step(p_sm[c][i], sig.p_line[i], sig.w_e[i], t_s, h);
            fc[c][i] = o.f_contact;
            regime[c][i] = o.regime;
            hh[c][i] = o.h;
            let (mu_oil, _) = oil_viscosity(t_s);
            mu_oil_s[c][i] = mu_oil;
            t_surf[c][i] = t_s;
            let s = (sig.w_e[i] - w_s[c][i]).abs();
            let torque = theta.kappa_v * cl[c].viscous_gain(o.h, mu_oil, s) * s
                + cl[c].n_s
                    * cl[c].r_m()
                    * theta.mu(s)
                    * cl[c].temp_factor(t_s)
                    * o.f_contact.max(0.0);
            thermal.step(torque * s, sig.t_oil[i], h);
        }
    }
    // 3. slip segments of clutch k
    let slip_raw: Vec<f64> = (0..n).map(|i| sig.w_e[i] - w_s[ik][i]).collect();
    let mut seg_mask = vec![false; n];
    for i in 0..n {
        seg_mask[i] = slip_raw[i].abs() > cfg.segment_slip;
    }
    // split runs at sign changes
    let mut segments = Vec::new();
    for (a, b) in runs(&seg_mask) {
        let mut s = a;
        for i in a + 1..b {
            if slip_raw[i].signum() != slip_raw[i - 1].signum() {
                segments.push((s, i));
                s = i;
            }
        }
        segments.push((s, b));
    }
    let need_hub = cfg.w_in < 1.0;
    let pkp = [cl[0].p_kiss(), cl[1].p_kiss()];
    let min_len = (cfg.min_window / h).round() as usize;
    let mut gate = GateStats {
        total: n,
        ..Default::default()
    };
    let mut contact: Vec<(usize, FrictionSample)> = Vec::new();
    let mut squeeze: Vec<(usize, FrictionSample)> = Vec::new();
    for &(a, b) in &segments {
        if b - a < win {
            continue;
        }
        let d = &derivative;
        let (we_s, dwe) = seg_apply(d, &sig.w_e, a, b, h)?;
        let (wk_s, dwk) = seg_apply(d, w_s[ik], a, b, h)?;
        let (wj_s, _) = seg_apply(d, w_s[ij], a, b, h)?;
        let drive = d.smooth(&t_drive[a..b], h)?;
        let pk = d.smooth(&p[ik][a..b], h)?;
        let pj = d.smooth(&p[ij][a..b], h)?;
        let fck = d.smooth(&fc[ik][a..b], h)?;
        let fcj = d.smooth(&fc[ij][a..b], h)?;
        let hk = d.smooth(&hh[ik][a..b], h)?;
        let hj = d.smooth(&hh[ij][a..b], h)?;
        let wd = match (&sig.w_d, need_hub) {
            (Some(w), true) => Some(seg_apply(d, w, a, b, h)?),
            _ => None,
        };
        gate.in_slip_segments += b - a;
        let mut gated = vec![false; b - a];
        let mut sq = vec![false; b - a];
        let mut smp = Vec::with_capacity(b - a);
        // the other clutch in contact but not slipping is stuck: it carries whatever torque
        // holds it, not the capacity `t_other` models. An upshift's off-going clutch at the
        // inertia phase's start, its chamber drained below P_kp + dp_min while its squeezed
        // film still holds, breaks loose a few ms later: E8's K2 read μ 20 % off in each 1-2
        // window's first ~10 ms and the fit took κ_v 0.4 or 2.2 by the hand-over's timing
        // (0.85 without them). (Half the derivative's window around them left out as well
        // took the noisy E4 seeds' high-slip start of the 2-3 window, 9 samples, and with
        // it μ_v's lever: median error 3.3e-5 -> 4.7e-5 s/rad.)
        let stuck_j: Vec<bool> = (0..b - a)
            .map(|q| fcj[q] > 0.0 && (we_s[q] - wj_s[q]).abs() <= cfg.segment_slip)
            .collect();
        for q in 0..b - a {
            let i = a + q;
            let slip_k = we_s[q] - wk_s[q];
            let slip_j = we_s[q] - wj_s[q];
            let s = slip_k.abs();
            let g_k = cl[ik].viscous_gain(hk[q], mu_oil_s[ik][i], s);
            let g_j = cl[ij].viscous_gain(hj[q], mu_oil_s[ij][i], slip_j.abs());
            let t_other = slip_j.signum()
                * (g_j * slip_j.abs()
                    + cl[ij].n_s
                        * cl[ij].r_m()
                        * cfg.theta_other.mu(slip_j.abs())
                        * fcj[q].max(0.0));
            let j_e = cfg.driveline.j_e;
            let y_in = y_drum(drive[q], 0.0, j_e, dwe[q], t_other);
            let mut hub_ok = true;
            let y = if let Some((wd_s, dwd)) = &wd {
                // engaged gear from the speed ratio (within 2 %)
                let ratio_of = |w: f64| {
                    if wd_s[q].abs() < 1.0 {
                        return None;
                    }
                    let r = w / wd_s[q];
                    cfg.driveline
                        .ratios
                        .iter()
                        .copied()
                        .find(|&rg| ((r - rg) / rg).abs() < 0.02)
                };
                match ratio_of(wk_s[q]) {
                    Some(r_k) => {
                        let r_j = ratio_of(wj_s[q]).unwrap_or(0.0);
                        let j_k = if ik == 0 {
                            cfg.driveline.j_1
                        } else {
                            cfg.driveline.j_2
                        };
                        let j_j = if ij == 0 {
                            cfg.driveline.j_1
                        } else {
                            cfg.driveline.j_2
                        };
                        let y_out = y_hub(
                            j_k,
                            dwk[q],
                            r_k,
                            cfg.driveline.j_v,
                            r_j,
                            j_j,
                            dwd[q],
                            cfg.driveline.road_load(wd_s[q]),
                            t_other,
                        );
                        y_fused(cfg.w_in, y_in, y_out)
                    }
                    None => {
                        hub_ok = false;
                        y_in
                    }
                }
            } else {
                y_in
            };
            // the μ family of the plant (§2.2 "like with like"): μ(s)·[1 + k_T (T̂_s − T_ref)]
            let f = cl[ik].n_s * cl[ik].r_m() * fck[q].max(0.0) * cl[ik].temp_factor(t_surf[ik][i]);
            smp.push(FrictionSample {
                s,
                f,
                g: g_k,
                y: y * slip_k.signum(),
                // y = F μ + κ_v g s + ΔJ_e a: the drum side's share of −(J_e − Ĵ_e) dω_e/dt
                a: if cfg.estimate_j_e {
                    cfg.w_in * dwe[q] * slip_k.signum()
                } else {
                    0.0
                },
            });
            let p_ok = pk[q] > pkp[ik] + cfg.dp_min;
            let s_ok = s > cfg.s_min;
            let j_ok = pj[q] < pkp[ij] + cfg.dp_min && !stuck_j[q];
            let c_ok = regime[ik][i] == Regime::Contact;
            gate.pressure_ok += p_ok as usize;
            gate.slip_ok += s_ok as usize;
            gate.other_released += j_ok as usize;
            gate.contact += c_ok as usize;
            gated[q] = p_ok && s_ok && j_ok && c_ok && hub_ok;
            sq[q] = s_ok && j_ok && regime[ik][i] == Regime::Squeeze && hub_ok;
            gate.gated += gated[q] as usize;
        }
        for (ra, rb) in runs(&gated) {
            if rb - ra >= min_len {
                gate.in_long_windows += rb - ra;
                contact.extend((ra..rb).map(|q| (a + q, smp[q])));
            }
        }
        for (ra, rb) in runs(&sq) {
            if rb - ra >= min_len {
                squeeze.extend((ra..rb).map(|q| (a + q, smp[q])));
            }
        }
    }
    if contact.is_empty() {
        return Err(EstimError::Excitation(format!(
            "no valid engagement window of clutch {k} (>= {} ms): of {} samples, {} slip with |Δω| > {} rad/s, \
             {} have P_{k} > P_kp + {:.1} bar, {} |Δω| > {} rad/s, {} the other clutch released, {} film contact, \
             {} pass all gates, {} in windows >= {} ms",
            cfg.min_window * 1e3,
            gate.total,
            gate.in_slip_segments,
            cfg.segment_slip,
            gate.pressure_ok,
            cfg.dp_min / 1e5,
            gate.slip_ok,
            cfg.s_min,
            gate.other_released,
            gate.contact,
            gate.gated,
            gate.in_long_windows,
            cfg.min_window * 1e3
        )));
    }
    // windows (contiguous sample indices)
    let mut windows = Vec::new();
    {
        let mut s = 0;
        for q in 1..=contact.len() {
            if q == contact.len() || contact[q].0 != contact[q - 1].0 + 1 {
                windows.push(Window {
                    t_start: sig.t[contact[s].0],
                    t_end: sig.t[contact[q - 1].0],
                    samples: q - s,
                });
                s = q;
            }
        }
    }
    let samples: Vec<FrictionSample> = contact.iter().map(|c| c.1).collect();
    let sample_times: Vec<f64> = contact.iter().map(|c| sig.t[c.0]).collect();
    // what the data determine (§3.9 item 1; the Stribeck region under the prior's shape)
    let cov = excitation::Coverage::of(&samples, &cfg.pe);
    let s_st = cfg.prior.w_st * 3f64.powf(1.0 / cfg.prior.delta);
    let n_st = samples.iter().filter(|x| x.s <= s_st).count();
    let mut gaps = cov.failures(&cfg.pe);
    if n_st < cfg.stribeck_min_samples {
        gaps.push(format!(
            "{n_st} samples in the Stribeck region s <= {s_st:.1} rad/s ((s/w_st)^delta <= 3 \
             under the prior), need {}",
            cfg.stribeck_min_samples
        ));
    }
    // viscous pass
    let n_squeeze = squeeze.len();
    let kappa_v_squeeze = if n_squeeze >= 20 {
        let phi = nalgebra::DMatrix::from_fn(n_squeeze, 1, |i, _| squeeze[i].1.g * squeeze[i].1.s);
        let y = nalgebra::DVector::from_fn(n_squeeze, |i, _| squeeze[i].1.y);
        batch::solve(&phi, &y)
            .ok()
            .map(|r| (r.theta[0], r.std_err[0]))
    } else {
        None
    };
    // the acceleration column's noise: the measured engine-speed noise through the derivative
    // filter (σ_a = gain σ̂), which also enters y as −J_e n_a (errors in variables)
    let var_a = (cfg.w_in * derivative.derivative_noise_gain(h)? * speed_noise).powi(2);
    let fit_cfg = FitConfig {
        extra_linear: cfg.estimate_j_e,
        extra_eiv: cfg.estimate_j_e.then_some((var_a, cfg.driveline.j_e)),
        ..cfg.fit.clone()
    };
    let stage = Stage {
        cfg,
        samples: &samples,
        kappa_v_squeeze,
    };
    // 1. the full model (every Stribeck parameter estimated), where the data may determine it
    let mut chosen = None;
    if gaps.is_empty() {
        match stage.fit(&fit_cfg) {
            Ok(f) if !f.fit.at_bounds().is_empty() => gaps.push(format!(
                "{} on the bounds of the free fit",
                f.fit.at_bounds().join(", ")
            )),
            Ok(f) => {
                // μ_k is the level the friction falls to once the Stribeck term has decayed: a
                // free fit whose own decay lies beyond the observed slip has extrapolated it
                if let Some(why) = undecayed_gap(&samples, &f.fit.params, cfg.stribeck_min_samples)
                {
                    gaps.push(why);
                } else {
                    let f = stage.finish(f, &cfg.pe)?;
                    if f.pe.accepted() {
                        chosen = Some(f);
                    } else {
                        gaps.extend(f.pe.failures.iter().cloned());
                    }
                }
            }
            Err(e) => gaps.push(format!("free fit: {e}")),
        }
    }
    // 2. the §3.6 reduced model on the identifiable subset: the shape (ω_st, δ) held at the
    //    prior; μ_s tied to μ_k (prior ratio) without Stribeck-region samples, μ_v where the
    //    slip range is short; then, while the model fails its checks (a column not separable,
    //    §3.9 items 2 and 4 on the remaining columns), μ_v, μ_s and last κ_v (the viscous-pass
    //    value, else nominal) are held too, so it is refused only when even μ_k is not
    //    determined
    let chosen = match chosen {
        Some(c) => (c, Vec::new()),
        None if !reduced => {
            return Err(EstimError::Excitation(format!(
                "clutch {k}: {}",
                gaps.join("; ")
            )))
        }
        None => {
            let why = gaps.join("; ");
            let ratio = cov.s_max_obs / cov.s_min_obs;
            let mut why_s = (n_st < cfg.stribeck_min_samples).then(|| {
                format!(
                    "{n_st} samples in the Stribeck region s <= {s_st:.1} rad/s, need {}",
                    cfg.stribeck_min_samples
                )
            });
            let mut why_v = (ratio.is_nan() || ratio < cfg.pe.min_ratio).then(|| {
                format!(
                    "slip range {:.1}..{:.1} rad/s spans a ratio {ratio:.2} < {}",
                    cov.s_min_obs, cov.s_max_obs, cfg.pe.min_ratio
                )
            });
            let mut why_kv: Option<String> = None;
            let pe_reduced = cfg.pe.for_reduced();
            let mut failure = String::new();
            loop {
                let held_cfg = FitConfig {
                    hold_shape: Some((cfg.prior.w_st, cfg.prior.delta)),
                    ties: stribeck::Ties::ratios_of(why_s.is_some(), why_v.is_some(), &cfg.prior),
                    kappa_v_fixed: why_kv
                        .as_ref()
                        .map(|_| kappa_v_squeeze.map_or(cfg.prior.kappa_v, |kv| kv.0)),
                    ..fit_cfg.clone()
                };
                failure = match stage.fit(&held_cfg) {
                    Ok(f) if f.fit.reduced => "not separable from the other columns".to_string(),
                    Ok(f) if !f.fit.at_bounds().is_empty() => {
                        format!("{} on the bounds", f.fit.at_bounds().join(", "))
                    }
                    Ok(f) => {
                        let f = stage.finish(f, &pe_reduced)?;
                        if f.pe.accepted() {
                            break Some(f);
                        }
                        f.pe.failures.join("; ")
                    }
                    Err(e) => e.to_string(),
                };
                let next = |p: &str| format!("{p} not determined with the shape held ({failure})");
                if why_v.is_none() {
                    why_v = Some(next("μ_v"));
                } else if why_s.is_none() {
                    why_s = Some(next("μ_s"));
                } else if why_kv.is_none() {
                    why_kv = Some(next("κ_v"));
                } else {
                    break None;
                }
            }
            .map(|mut f| {
                f.kappa_v_held |= why_kv.is_some();
                let held = held_list(cfg, &why, why_s, why_v, why_kv, kappa_v_squeeze);
                (f, held)
            })
            .ok_or_else(|| {
                EstimError::Excitation(format!(
                    "clutch {k}: μ_k not determined even by the reduced model (w_st, delta held \
                     at the prior, mu_s, mu_v tied to mu_k, kappa_v held): {failure} [the full \
                     model: {why}]"
                ))
            })?
        }
    };
    let (chosen, held) = chosen;
    for hp in &held {
        notes.push(hp.note());
    }
    let Chosen {
        fit,
        kappa_v_held,
        samples,
        j_e,
        pe,
        notes: fit_notes,
    } = chosen;
    notes.extend(fit_notes);
    let fp = fit.params;
    let g_mean = samples.iter().map(|x| x.g).sum::<f64>() / samples.len() as f64;
    let b_v = fp.kappa_v * g_mean;
    let b_v_se = fit.std_err[3] * g_mean;
    let s_lo = pe.coverage.s_min_obs;
    let s_hi = pe.coverage.s_max_obs;
    // report the friction at the windows' mean estimated surface temperature (§3.10)
    let sample_factor: Vec<f64> = contact
        .iter()
        .map(|c| cl[ik].temp_factor(t_surf[ik][c.0]))
        .collect();
    let t_surf_mean = contact.iter().map(|c| t_surf[ik][c.0]).sum::<f64>() / contact.len() as f64;
    let f_mean = cl[ik].temp_factor(t_surf_mean);
    let params = StribeckParams {
        mu_s: fp.mu_s * f_mean,
        mu_k: fp.mu_k * f_mean,
        mu_v: fp.mu_v * f_mean,
        ..fp
    };
    let mut std_err = fit.std_err;
    for e in std_err.iter_mut().take(3) {
        *e *= f_mean;
    }
    let mu_vs_slip = log_space(s_lo, s_hi, cfg.n_curve)
        .into_iter()
        .map(|s| (s, params.mu(s)))
        .collect();
    Ok(OfflineResult {
        clutch: k,
        params,
        std_err,
        t_surf_mean,
        sample_factor,
        fit,
        pe,
        kappa_v_squeeze,
        n_squeeze,
        kappa_v_held,
        b_v,
        b_v_se,
        windows,
        samples,
        sample_times,
        mu_vs_slip,
        gate,
        w_in: cfg.w_in,
        j_e,
        derivative,
        speed_noise,
        held,
        notes,
    })
}

/// Convenience: estimate from a log.
pub fn estimate_log(log: &Log, cfg: &OfflineConfig) -> Result<OfflineResult, EstimError> {
    let sig = Signals::from_log(log, cfg.w_in < 1.0)?;
    estimate(&sig, cfg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mu_k_needs_samples_where_the_fitted_stribeck_term_has_decayed() {
        let sample = |s: f64| FrictionSample {
            s,
            f: 1.0,
            g: 0.0,
            y: 0.0,
            a: 0.0,
        };
        // slip 15-100 rad/s
        let samples: Vec<_> = (0..200)
            .map(|k| sample(15.0 + 85.0 * k as f64 / 199.0))
            .collect();
        let fitted = |w_st: f64, delta: f64| StribeckParams {
            w_st,
            delta,
            ..StribeckParams::healthy()
        };
        // ω̂_st 8, δ̂ 1: decayed from 24 rad/s, every sample beyond
        assert_eq!(undecayed_gap(&samples, &fitted(8.0, 1.0), 20), None);
        // ω̂_st 76: decayed only from 228 rad/s
        let why = undecayed_gap(&samples, &fitted(76.0, 1.0), 20).expect("a gap");
        assert!(
            why.starts_with("0 samples") && why.contains("228.0 rad/s"),
            "{why}"
        );
        // ω̂_st 30, δ̂ 2: from 52 rad/s, 113 samples (52-100 rad/s)
        assert_eq!(undecayed_gap(&samples, &fitted(30.0, 2.0), 20), None);
        assert!(undecayed_gap(&samples, &fitted(30.0, 2.0), 200).is_some());
    }

    #[test]
    fn runs_of_true() {
        let m = [false, true, true, false, true, false, false, true];
        assert_eq!(runs(&m), vec![(1, 3), (4, 5), (7, 8)]);
        assert!(runs(&[false; 4]).is_empty());
    }

    #[test]
    fn automatic_window_rule() {
        let cfg = OfflineConfig::new(1);
        let w = |s: f64| match auto_derivative(s, &cfg) {
            OfflineDerivative::SavitzkyGolay { window, order } => {
                assert_eq!(order, 3);
                window
            }
            OfflineDerivative::Butterworth { .. } => 0,
        };
        // N = 11 + 86 σ, odd, ≤ 61
        assert_eq!(w(0.0), 11);
        assert_eq!(w(0.1), 21);
        assert_eq!(w(0.25), 33);
        assert_eq!(w(0.507), 55);
        assert_eq!(w(3.0), 61);
    }

    #[test]
    fn mismatched_signal_lengths_are_an_error() {
        let n = 100;
        let v = vec![0.0; n];
        let sig = Signals {
            t: (0..n).map(|i| i as f64 * 1e-3).collect(),
            h: 1e-3,
            w_e: v.clone(),
            w_1: v.clone(),
            w_2: v[..50].to_vec(),
            p_1: v.clone(),
            p_2: v.clone(),
            p_line: v.clone(),
            p_man: v.clone(),
            t_oil: v.clone(),
            spark: None,
            w_d: None,
        };
        assert!(matches!(
            estimate(&sig, &OfflineConfig::new(1)),
            Err(EstimError::Config(_))
        ));
        assert!(matches!(
            estimate(&sig, &OfflineConfig::new(3)),
            Err(EstimError::Config(_))
        ));
    }
}
