//! Online (run-time) friction estimator for the controller FMU — estimation-and-control.md
//! §3.8 with the shared building blocks of §3.3–§3.6 and the acceptance rules of §3.9.
//!
//! Call [`OnlineEstimator::step`] once per control period `h` (1 ms) with the current sensor
//! values ([`OnlineInputs`]); it returns [`OnlineOutputs`]. The step is **allocation-free** and
//! the whole estimator is plain data (`Clone` copies it; [`OnlineEstimator::save`] /
//! [`OnlineEstimator::restore`] serialize it to `f64`s for FMU states).
//!
//! Per tick:
//! 1. `T̂_e` (nominal engine model), `T_pump`; film and surface-temperature models of both
//!    clutches on the measured pressures.
//! 2. For each clutch k: `z_k = T̂_e − T_pump − T̂_c,j` (the other clutch's torque from its film
//!    model and its current estimate) and the regressor
//!    `φ_k = sgn(Δω_k)·[F(1 − E), F E, F s, g s]`, `F = n_f R_m F_c [1 + k_T (T̂_s − T_ref)]`,
//!    with the held shape `(ω_st, δ)`.
//! 3. The **same** SVF (§3.4) filters ω_e (giving ω̇_e), `z_k` and every column of φ_k, so that
//!    `y_k = SVF[z_k] − J_e SVF'[ω_e] = SVF[φ_k]ᵀ θ` holds with the filter lag cancelled.
//! 4. Causal gating as §3.7 (`P_k > P_kp,k + ΔP_min`, `|Δω_k| > s_min`,
//!    `P_j < P_kp,j + ΔP_min`, film in contact). The first `settle` samples of a window are
//!    skipped (filter memory of pre-window data); samples are held in a fixed buffer until the
//!    window is `min_window` long, then passed to the RLS ([`Rls`], λ forgetting, Joseph form,
//!    trace bound, jump reset); no update — and no forgetting — outside windows.
//! 5. §3.6 reduced model, chosen per window at its end on the window's own samples [R]: a
//!    window that does not reach the Stribeck region (fewer than `stribeck_min_samples`
//!    samples with `(s/ω_st)^δ ≤ 3`) cannot determine μ_s, one whose `F·s` column is
//!    explained by the others (variance inflation > `vif_max`) cannot determine μ_v. Three
//!    companions of the RLS estimate ([`Constrained`]: μ_s, μ_v or both tied to μ_k at their
//!    ratios at the window start) run through every window with the conditional gain of the
//!    same P; the window end adopts the one its data allow. A free fit had let the undetermined
//!    parameter absorb the reconstruction's residual: μ_s 37-82 % high from coast downshifts
//!    that end at 40 rad/s of slip (E9).
//! 6. At the end of each window the §3.9 checks run on the accumulated (exponentially
//!    forgotten) statistics, for the window's model: slip-bin coverage (for the reduced model,
//!    one filled bin: the level μ_k, as offline), `λ_min`/condition of the scaled information
//!    matrix of the model's free directions, residual RMS ≤ 5 % of mean |y|, and the physical
//!    bounds. `valid` is latched until the next window end.

use nalgebra::{Matrix4, SMatrix, SymmetricEigen};

use super::excitation::PeConfig;
use super::filters::Svf2;
use super::friction_model::{oil_viscosity, ClutchNominal, FilmModel, Regime, ThermalModel};
use super::rls::{Constrained, Rls, RlsConfig};
use super::stribeck::{log_space, regressor, FrictionSample, StribeckParams, LOWER, UPPER};
use super::torque::{EngineNominal, EngineTorqueEstimator};
use super::EstimError;

/// Largest supported `min_window` in samples (fixed pending buffer).
pub const MAX_PENDING: usize = 512;

/// Online estimator configuration (controller parameters, §5.5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnlineConfig {
    /// control period [s]
    pub h: f64,
    /// SVF natural frequency [Hz] and damping (`f_svf`, `zeta_svf`)
    pub f_svf: f64,
    pub zeta_svf: f64,
    pub rls: RlsConfig,
    /// nominal friction per clutch (`theta_nom_Kx`): RLS start and held shape (ω_st, δ)
    pub theta_nom: [StribeckParams; 2],
    pub dp_min: f64,
    pub s_min: f64,
    /// minimum window [s] and skipped settling time at a window start [s]
    pub min_window: f64,
    pub settle: f64,
    pub j_e: f64,
    pub engine: EngineNominal,
    pub pe: PeConfig,
    /// §3.6 reduced model per window [R]: μ_s is determined by a window only where it
    /// reaches the Stribeck region, at least this many samples with `(s/ω_st)^δ ≤ 3`
    /// (`E = exp(−(s/ω_st)^δ) ≥ e⁻³`; §3.9 asks 20 samples per slip bin); μ_v only where the
    /// `F·s` column is not explained by the others, variance inflation `VIF ≤ vif_max` over
    /// the window. Otherwise the window keeps the curve's shape: the parameter moves with
    /// μ_k (its ratio to μ_k held).
    pub stribeck_min_samples: usize,
    pub vif_max: f64,
}

impl Default for OnlineConfig {
    fn default() -> Self {
        OnlineConfig {
            h: 1e-3,
            f_svf: Svf2::F_DEFAULT,
            zeta_svf: Svf2::ZETA_DEFAULT,
            rls: RlsConfig::default(),
            theta_nom: [StribeckParams::healthy(); 2],
            dp_min: 0.3e5,
            s_min: 1.0,
            min_window: 0.1,
            settle: 0.025,
            j_e: 0.20,
            engine: EngineNominal::default(),
            pe: PeConfig::default(),
            stribeck_min_samples: 20,
            vif_max: 10.0,
        }
    }
}

/// Sensor values at one tick (interface names, SI units).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OnlineInputs {
    pub eng_speed: f64,
    pub dct_w_in1: f64,
    pub dct_w_in2: f64,
    pub hyd_p_c1: f64,
    pub hyd_p_c2: f64,
    pub hyd_p_line: f64,
    pub eng_p_man: f64,
    pub oil_t: f64,
    /// the controller's own commanded spark advance [deg]
    pub eng_spark_adv: f64,
}

/// Estimate of one clutch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutchEstimate {
    /// `θ̂_f` at the reference temperature `T_ref` (shape held from `theta_nom`)
    pub theta_ref: StribeckParams,
    /// estimated surface temperature [K] and the friction temperature factor there
    pub t_surf: f64,
    pub temp_factor: f64,
    /// §3.9 acceptance of the accumulated data (latched at the last window end)
    pub valid: bool,
    /// condition number of the scaled information matrix at the last window end
    pub cond: f64,
    /// currently inside a valid window
    pub in_window: bool,
    /// reconstructed (filtered) clutch torque `y` [N·m]
    pub torque: f64,
    /// accepted RLS updates
    pub updates: u64,
    /// slip range `[min, max]` of the accepted samples [rad/s]
    pub slip_range: [f64; 2],
    /// completed windows (each ran the §3.9 acceptance; `valid` is its result)
    pub windows: u64,
    /// §3.6 reduced model at the last window end: `[μ_s, μ_v]` not determined by the window
    /// and moved with μ_k instead (`OnlineConfig::stribeck_min_samples`, `vif_max`)
    pub reduced: [bool; 2],
}

impl ClutchEstimate {
    /// `θ̂_f` at the current estimated surface temperature (μ_s, μ_k, μ_v scaled).
    pub fn theta_now(&self) -> StribeckParams {
        let f = self.temp_factor;
        StribeckParams {
            mu_s: self.theta_ref.mu_s * f,
            mu_k: self.theta_ref.mu_k * f,
            mu_v: self.theta_ref.mu_v * f,
            ..self.theta_ref
        }
    }
}

/// Outputs of one tick (`est_*` diagnostics of §5.3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OnlineOutputs {
    /// `est_acc_eng`, `est_acc_in1`, `est_acc_in2` [rad/s²]
    pub acc_eng: f64,
    pub acc_in1: f64,
    pub acc_in2: f64,
    /// engine torque estimate `T̂_e` [N·m]
    pub t_e: f64,
    pub clutch: [ClutchEstimate; 2],
}

/// Per-clutch run-time state (plain data).
#[derive(Debug, Clone, PartialEq)]
struct ClutchState {
    svf_z: Svf2,
    svf_phi: [Svf2; 4],
    svf_p: Svf2,
    film: FilmModel,
    thermal: ThermalModel,
    rls: Rls<4>,
    /// the window's reduced-model companions (§3.6), tied: μ_s, μ_v, both
    alt: [Constrained<4>; 3],
    alt_res2: [f64; 3],
    /// this window's own statistics for the model choice: scaled information (no
    /// forgetting), samples in the Stribeck region and all samples
    win_info: Matrix4<f64>,
    win_st: f64,
    win_n: f64,
    reduced: [bool; 2],
    run: usize,
    pending: [[f64; 5]; MAX_PENDING],
    n_pending: usize,
    /// exponentially forgotten statistics for §3.9: scaled information, slip bins,
    /// slip range, residual and |y|
    info: Matrix4<f64>,
    n_eff: f64,
    bins: [f64; 5],
    s_lo: f64,
    s_hi: f64,
    res2: f64,
    yabs: f64,
    valid: bool,
    cond: f64,
    torque: f64,
    windows: u64,
}

impl ClutchState {
    /// Starts a window's model choice: the companions from the current estimate, tying
    /// μ_s, μ_v or both to μ_k at their present ratios (held where μ_k is not positive), and
    /// cleared window statistics.
    fn arm_window(&mut self) {
        let th = self.rls.theta();
        let tie = |j: usize| {
            let mut v = nalgebra::Vector4::zeros();
            v[j] = 1.0;
            if th[0] > 1e-6 {
                v[0] = -th[j] / th[0];
            }
            v
        };
        let (ts, tv) = (tie(1), tie(2));
        let z = nalgebra::Vector4::zeros();
        let pairs = [(ts, z), (tv, z), (ts, tv)];
        for (a, (c0, c1)) in self.alt.iter_mut().zip(pairs) {
            let mut c = SMatrix::<f64, 4, 2>::zeros();
            c.set_column(0, &c0);
            c.set_column(1, &c1);
            *a = self.rls.companion(c);
        }
        self.alt_res2 = [self.res2; 3];
        self.win_info = Matrix4::zeros();
        self.win_st = 0.0;
        self.win_n = 0.0;
    }
}

/// The online estimator for both clutches.
#[derive(Debug, Clone, PartialEq)]
pub struct OnlineEstimator {
    cfg: OnlineConfig,
    nominal: [ClutchNominal; 2],
    scale: [[f64; 4]; 2],
    edges: [f64; 6],
    svf_we: Svf2,
    svf_w1: Svf2,
    svf_w2: Svf2,
    engine: EngineTorqueEstimator,
    c: [ClutchState; 2],
    initialized: bool,
    min_len: usize,
    settle_len: usize,
}

fn rls_scale(t: &StribeckParams) -> [f64; 4] {
    // parameter magnitudes for the scaled RLS (μ_v may be 0 nominally: floor 1e-5 s/rad)
    [
        t.mu_k.abs().max(0.01),
        t.mu_s.abs().max(0.01),
        t.mu_v.abs().max(1e-5),
        t.kappa_v.abs().max(0.1),
    ]
}

impl OnlineEstimator {
    pub fn new(cfg: OnlineConfig) -> Result<Self, EstimError> {
        let min_len = (cfg.min_window / cfg.h).round() as usize;
        let settle_len = (cfg.settle / cfg.h).round() as usize;
        if cfg.h.is_nan() || cfg.h <= 0.0 || min_len == 0 || min_len > MAX_PENDING {
            return Err(EstimError::Config(format!(
                "online estimator: h = {} s and min_window = {} s must give 1..{MAX_PENDING} samples",
                cfg.h, cfg.min_window
            )));
        }
        let svf = Svf2::new(cfg.f_svf, cfg.zeta_svf, cfg.h)?;
        let nominal = [ClutchNominal::k1(), ClutchNominal::k2()];
        let mut cs = Vec::with_capacity(2);
        let mut scale = [[0.0; 4]; 2];
        for k in 0..2 {
            let t = cfg.theta_nom[k];
            scale[k] = rls_scale(&t);
            cs.push(ClutchState {
                svf_z: svf,
                svf_phi: [svf; 4],
                svf_p: svf,
                film: FilmModel::new(nominal[k]),
                thermal: ThermalModel::new(nominal[k], 353.0),
                rls: Rls::new([t.mu_k, t.mu_s, t.mu_v, t.kappa_v], scale[k], cfg.rls)?,
                alt: [Constrained::zeros(); 3],
                alt_res2: [0.0; 3],
                win_info: Matrix4::zeros(),
                win_st: 0.0,
                win_n: 0.0,
                reduced: [false; 2],
                run: 0,
                pending: [[0.0; 5]; MAX_PENDING],
                n_pending: 0,
                info: Matrix4::zeros(),
                n_eff: 0.0,
                bins: [0.0; 5],
                s_lo: f64::INFINITY,
                s_hi: 0.0,
                res2: 0.0,
                yabs: 0.0,
                valid: false,
                cond: f64::INFINITY,
                torque: 0.0,
                windows: 0,
            });
        }
        let c1 = cs
            .pop()
            .ok_or_else(|| EstimError::Config("internal".into()))?;
        let c0 = cs
            .pop()
            .ok_or_else(|| EstimError::Config("internal".into()))?;
        let (mut c0, mut c1) = (c0, c1);
        c0.arm_window();
        c1.arm_window();
        let e = log_space(cfg.pe.s_min, cfg.pe.s_max, 6);
        Ok(OnlineEstimator {
            cfg,
            nominal,
            scale,
            edges: [e[0], e[1], e[2], e[3], e[4], e[5]],
            svf_we: svf,
            svf_w1: svf,
            svf_w2: svf,
            engine: EngineTorqueEstimator::new(cfg.engine),
            c: [c0, c1],
            initialized: false,
            min_len,
            settle_len,
        })
    }

    /// The kiss points the feedforward inverts with (`p_kp[k]` of clutch k+1 [Pa], static,
    /// piston advancing: the fill adaptation's learned values, which read the knee of a
    /// stroke, so they hold the seal friction): the film model's return-spring preload
    /// becomes `P_kp A_p − k_rs x_kiss − F_seal`, so its normal force (applied force less the
    /// seal's) is zero at the same pressure as the feedforward's. (With the nominal preload
    /// a unit whose spring is 15 % weak read as a μ 4–5 % high: the estimator's force was
    /// short by the learned kiss-point shift, and the feedforward, inverting with the learned
    /// kiss point and the high μ, corrected the shift twice; the K2 of the last 1-2 then took
    /// 7 N·m too little at the hand-over and the engine flared 40 rpm.) A non-finite or
    /// non-positive value leaves that clutch's preload as it is.
    pub fn set_kiss_points(&mut self, p_kp: [f64; 2]) {
        for (k, pk) in p_kp.into_iter().enumerate() {
            if !(pk.is_finite() && pk > 0.0) {
                continue;
            }
            let n = &mut self.nominal[k];
            n.f_rs0 = pk * n.a_p - n.k_rs * n.x_kiss - n.f_seal;
            self.c[k].film.nominal.f_rs0 = n.f_rs0;
            self.c[k].thermal.nominal.f_rs0 = n.f_rs0;
        }
    }

    fn theta_ref(&self, k: usize) -> StribeckParams {
        let th = self.c[k].rls.theta();
        StribeckParams {
            mu_k: th[0],
            mu_s: th[1],
            mu_v: th[2],
            kappa_v: th[3],
            ..self.cfg.theta_nom[k]
        }
    }

    /// One control period. Non-finite inputs: no update (the previous estimate is kept) and
    /// `valid = false` for both clutches.
    pub fn step(&mut self, u: &OnlineInputs) -> OnlineOutputs {
        self.step_tapped(u, &mut |_, _, _| {})
    }

    /// [`OnlineEstimator::step`] that also passes every sample given to the RLS to `tap` as
    /// `(clutch index, φ, y)` (unscaled, after filtering): the online windows' samples, for the
    /// E9b comparison with a batch fit on the same data. Allocation-free itself.
    pub fn step_tapped(
        &mut self,
        u: &OnlineInputs,
        tap: &mut dyn FnMut(usize, [f64; 4], f64),
    ) -> OnlineOutputs {
        let vals = [
            u.eng_speed,
            u.dct_w_in1,
            u.dct_w_in2,
            u.hyd_p_c1,
            u.hyd_p_c2,
            u.hyd_p_line,
            u.eng_p_man,
            u.oil_t,
            u.eng_spark_adv,
        ];
        if vals.iter().any(|v| !v.is_finite()) {
            for c in &mut self.c {
                c.valid = false;
                c.run = 0;
                c.n_pending = 0;
            }
            return self.outputs(f64::NAN);
        }
        let h = self.cfg.h;
        let w = [u.dct_w_in1, u.dct_w_in2];
        let p = [u.hyd_p_c1, u.hyd_p_c2];
        if !self.initialized {
            self.svf_we.reset(u.eng_speed);
            self.svf_w1.reset(u.dct_w_in1);
            self.svf_w2.reset(u.dct_w_in2);
            for ((c, nom), pk) in self.c.iter_mut().zip(self.nominal).zip(p) {
                c.thermal = ThermalModel::new(nom, u.oil_t);
                c.svf_p.reset(pk);
            }
        }
        let t_e = self
            .engine
            .update(u.eng_p_man, u.eng_speed, u.eng_spark_adv, h);
        let drive = t_e - self.cfg.engine.pump_torque(u.hyd_p_line, u.eng_speed);
        let (_, dwe) = self.svf_we.update(u.eng_speed);
        let we_f = self.svf_we.value();
        self.svf_w1.update(u.dct_w_in1);
        self.svf_w2.update(u.dct_w_in2);
        // film, thermal and torque of both clutches
        let mut torque = [0.0; 2];
        let mut phi_raw = [[0.0; 4]; 2];
        let mut contact = [false; 2];
        let mut slip = [0.0; 2];
        for k in 0..2 {
            let nom = self.nominal[k];
            let theta = self.theta_ref(k);
            let c = &mut self.c[k];
            let t_s = c.thermal.temps[0];
            let o = c.film.step(p[k], u.hyd_p_line, u.eng_speed, t_s, h);
            let (mu_oil, _) = oil_viscosity(t_s);
            let s = u.eng_speed - w[k];
            slip[k] = s;
            let sa = s.abs();
            let f = nom.n_s * nom.r_m() * o.f_contact.max(0.0) * nom.temp_factor(t_s);
            let g = nom.viscous_gain(o.h, mu_oil, sa);
            let x = FrictionSample {
                s: sa,
                f,
                g,
                y: 0.0,
                a: 0.0,
            };
            let r = regressor(&x, theta.w_st, theta.delta);
            let sg = s.signum();
            phi_raw[k] = [sg * r[0], sg * r[1], sg * r[2], sg * r[3]];
            torque[k] = sg * (f * theta.mu(sa) + theta.kappa_v * g * sa);
            contact[k] = o.regime == Regime::Contact;
            c.thermal.step((torque[k] * s).abs(), u.oil_t, h);
        }
        let pkp = [self.nominal[0].p_kiss(), self.nominal[1].p_kiss()];
        let wf = [self.svf_w1.value(), self.svf_w2.value()];
        for k in 0..2 {
            let j = 1 - k;
            let z = drive - torque[j];
            let c = &mut self.c[k];
            if !self.initialized {
                c.svf_z.reset(z);
                for (m, f) in c.svf_phi.iter_mut().enumerate() {
                    f.reset(phi_raw[k][m]);
                }
            }
            let (z_f, _) = c.svf_z.update(z);
            for (f, &x) in c.svf_phi.iter_mut().zip(&phi_raw[k]) {
                f.update(x);
            }
            c.svf_p.update(p[k]);
            c.torque = z_f - self.cfg.j_e * dwe;
        }
        // gating needs the other clutch's filtered pressure
        let pf = [self.c[0].svf_p.value(), self.c[1].svf_p.value()];
        for k in 0..2 {
            let j = 1 - k;
            let s_f = we_f - wf[k];
            let gate = pf[k] > pkp[k] + self.cfg.dp_min
                && s_f.abs() > self.cfg.s_min
                && slip[k].abs() > self.cfg.s_min
                && pf[j] < pkp[j] + self.cfg.dp_min
                && contact[k];
            let phi_f = [
                self.c[k].svf_phi[0].value(),
                self.c[k].svf_phi[1].value(),
                self.c[k].svf_phi[2].value(),
                self.c[k].svf_phi[3].value(),
            ];
            let y = self.c[k].torque;
            if gate {
                self.c[k].run += 1;
                let run = self.c[k].run;
                if run > self.settle_len {
                    let used = run - self.settle_len;
                    if used < self.min_len {
                        let c = &mut self.c[k];
                        if c.n_pending < MAX_PENDING {
                            c.pending[c.n_pending] = [phi_f[0], phi_f[1], phi_f[2], phi_f[3], y];
                            c.n_pending += 1;
                        }
                    } else {
                        if used == self.min_len {
                            for q in 0..self.c[k].n_pending {
                                let r = self.c[k].pending[q];
                                let phi = [r[0], r[1], r[2], r[3]];
                                if self.accept(k, phi, r[4], s_f.abs()) {
                                    tap(k, phi, r[4]);
                                }
                            }
                            self.c[k].n_pending = 0;
                        }
                        if self.accept(k, phi_f, y, s_f.abs()) {
                            tap(k, phi_f, y);
                        }
                    }
                }
            } else {
                if self.c[k].run >= self.settle_len + self.min_len {
                    self.end_of_window(k);
                }
                self.c[k].run = 0;
                self.c[k].n_pending = 0;
            }
        }
        self.initialized = true;
        let mut out = self.outputs(t_e);
        out.acc_eng = dwe;
        out.acc_in1 = self.svf_w1.derivative();
        out.acc_in2 = self.svf_w2.derivative();
        out
    }

    /// One accepted sample: RLS update and the §3.9 statistics (false: the RLS refused it,
    /// non-finite).
    fn accept(&mut self, k: usize, phi: [f64; 4], y: f64, s: f64) -> bool {
        let lam = self.cfg.rls.lambda;
        let sc = self.scale[k];
        let c = &mut self.c[k];
        // the companions first: their gains use P before this sample
        let mut e_alt = [0.0; 3];
        for (a, e) in c.alt.iter_mut().zip(e_alt.iter_mut()) {
            *e = c.rls.update_companion(a, &phi, y).unwrap_or(0.0);
        }
        if let Some(step) = c.rls.update(&phi, y) {
            let ps = nalgebra::Vector4::new(
                phi[0] * sc[0],
                phi[1] * sc[1],
                phi[2] * sc[2],
                phi[3] * sc[3],
            );
            let pp = ps * ps.transpose();
            c.info = c.info * lam + pp;
            c.win_info += pp;
            // in the Stribeck region: E = F·E / (F(1 − E) + F·E) ≥ e⁻³ (filtered columns)
            let f = phi[0] + phi[1];
            if f.abs() > 0.0 && phi[1] / f >= (-3.0f64).exp() {
                c.win_st += 1.0;
            }
            c.win_n += 1.0;
            for (r, e) in c.alt_res2.iter_mut().zip(e_alt) {
                *r = *r * lam + e * e;
            }
            c.n_eff = c.n_eff * lam + 1.0;
            for b in c.bins.iter_mut() {
                *b *= lam;
            }
            for b in 0..5 {
                if s >= self.edges[b] && (s < self.edges[b + 1] || (b == 4 && s <= self.edges[5])) {
                    c.bins[b] += 1.0;
                }
            }
            c.s_lo = c.s_lo.min(s);
            c.s_hi = c.s_hi.max(s);
            c.res2 = c.res2 * lam + step.innovation * step.innovation;
            c.yabs = c.yabs * lam + y.abs();
            true
        } else {
            false
        }
    }

    /// §3.9 acceptance on the accumulated statistics (at the end of a window), for the model
    /// the window chose ([`Self::choose_model`]): the information matrix is that of its free
    /// directions (a tied parameter moves with μ_k), and a window of the reduced model (μ_s
    /// or μ_v tied; the shape is always held) needs the slip coverage of the level μ_k only
    /// ([`PeConfig::for_reduced`]: one filled slip bin, not a sweep, as the offline reduced
    /// model) [R: with the full coverage rule the windows of ordinary launches whose slip
    /// stays above 15-35 rad/s were never accepted, so the feedforward never adapted].
    fn end_of_window(&mut self, k: usize) {
        self.choose_model(k);
        let theta = self.theta_ref(k);
        let sc = self.scale[k];
        let c = &mut self.c[k];
        let pe = if c.reduced[0] || c.reduced[1] {
            self.cfg.pe.for_reduced()
        } else {
            self.cfg.pe
        };
        c.windows += 1;
        c.arm_window();
        if c.n_eff < 1.0 {
            c.valid = false;
            return;
        }
        let filled = c
            .bins
            .iter()
            .filter(|&&b| b >= pe.min_per_bin as f64)
            .count();
        let ratio = if c.s_lo > 0.0 { c.s_hi / c.s_lo } else { 0.0 };
        // the free directions in the scaled parameters (θ = θ_s ⊙ scale): a tied parameter
        // p = r μ_k moves along the μ_k column, its own column is zero
        let mut t = Matrix4::<f64>::identity();
        for (j, tied) in [(1, c.reduced[0]), (2, c.reduced[1])] {
            if tied {
                t[(j, 0)] = if theta.mu_k.abs() > 1e-12 {
                    theta.to_array()[j] / theta.mu_k * sc[0] / sc[j]
                } else {
                    0.0
                };
                t[(j, j)] = 0.0;
            }
        }
        let info = t.transpose() * c.info * t;
        let d = info.diagonal().map(|v| (v / c.n_eff).sqrt().max(1e-300));
        let tied = [false, c.reduced[0], c.reduced[1], false];
        // unit diagonal; a tied (zero) direction becomes an eigenvalue 1, which lies between
        // the extremes of the free block's unit-diagonal matrix and so changes neither
        let norm = Matrix4::from_fn(|i, j| {
            if tied[i] || tied[j] {
                f64::from(u8::from(i == j))
            } else {
                info[(i, j)] / c.n_eff / (d[i] * d[j])
            }
        });
        let eig = SymmetricEigen::new(norm).eigenvalues;
        let (lmin, lmax) = (eig.min(), eig.max());
        c.cond = if lmin > 0.0 {
            lmax / lmin
        } else {
            f64::INFINITY
        };
        let resid_rel = (c.res2 / c.n_eff).sqrt() / (c.yabs / c.n_eff).max(1e-12);
        let a = theta.to_array();
        let in_bounds = (0..4).all(|i| a[i] >= LOWER[i] && a[i] <= UPPER[i]);
        c.valid = filled >= pe.min_bins
            && ratio >= pe.min_ratio
            && lmin >= pe.alpha_pe
            && c.cond <= pe.kappa_max
            && resid_rel <= pe.resid_max_rel
            && in_bounds;
    }

    /// §3.6 model choice at a window end on the window's own samples: μ_s is kept free when
    /// the window reaches the Stribeck region (`stribeck_min_samples`), μ_v when its
    /// column's variance inflation on the others is ≤ `vif_max`; otherwise the estimate is
    /// that of the companion run through the window with those parameters tied to μ_k.
    fn choose_model(&mut self, k: usize) {
        let (n_st, vif_max) = (self.cfg.stribeck_min_samples as f64, self.cfg.vif_max);
        let c = &mut self.c[k];
        if c.win_n < 1.0 {
            return;
        }
        let free_s = c.win_st >= n_st;
        let w = c.win_info;
        let vif = w
            .try_inverse()
            .map_or(f64::INFINITY, |wi| w[(2, 2)] * wi[(2, 2)]);
        // (VIF ≥ 1 in exact arithmetic: below it only from a numerically singular matrix)
        let free_v = vif.is_finite() && vif >= 1.0 - 1e-9 && vif <= vif_max;
        c.reduced = [!free_s, !free_v];
        let a = match (free_s, free_v) {
            (true, true) => return,
            (false, true) => 0,
            (true, false) => 1,
            (false, false) => 2,
        };
        c.rls.adopt(&c.alt[a]);
        c.res2 = c.alt_res2[a];
    }

    fn outputs(&self, t_e: f64) -> OnlineOutputs {
        let mk = |k: usize| {
            let c = &self.c[k];
            let t_s = c.thermal.temps[0];
            ClutchEstimate {
                theta_ref: self.theta_ref(k),
                t_surf: t_s,
                temp_factor: self.nominal[k].temp_factor(t_s),
                valid: c.valid,
                cond: c.cond,
                in_window: c.run > self.settle_len,
                torque: c.torque,
                updates: c.rls.updates(),
                slip_range: [c.s_lo, c.s_hi],
                windows: c.windows,
                reduced: c.reduced,
            }
        };
        OnlineOutputs {
            acc_eng: f64::NAN,
            acc_in1: f64::NAN,
            acc_in2: f64::NAN,
            t_e,
            clutch: [mk(0), mk(1)],
        }
    }

    /// Number of `f64` in a serialized state.
    pub const STATE_LEN: usize = 3 * 2 + 3 + 1 + 2 * Self::CLUTCH_LEN;
    const CLUTCH_LEN: usize = 2 * 6
        + 1
        + 2
        + Rls::<4>::STATE_LEN
        + 2
        + 5 * MAX_PENDING
        + 16
        + 1
        + 5
        + 2
        + 2
        + 3
        + 1
        + Self::MODEL_CHOICE_LEN;
    /// companions, their residuals, the window statistics and the reduced flags
    const MODEL_CHOICE_LEN: usize = 3 * Constrained::<4>::STATE_LEN + 3 + 16 + 2 + 2;

    /// Serializes the run-time state into `out` (`len ≥ STATE_LEN`); no allocation.
    pub fn save(&self, out: &mut [f64]) -> Result<(), EstimError> {
        if out.len() < Self::STATE_LEN {
            return Err(EstimError::Config(format!(
                "online state needs {} values",
                Self::STATE_LEN
            )));
        }
        let mut w = Writer { out, i: 0 };
        for f in [&self.svf_we, &self.svf_w1, &self.svf_w2] {
            w.put(&f.state());
        }
        w.put(&self.engine.state());
        w.put(&[if self.initialized { 1.0 } else { 0.0 }]);
        for c in &self.c {
            w.put(&c.svf_z.state());
            for f in &c.svf_phi {
                w.put(&f.state());
            }
            w.put(&c.svf_p.state());
            w.put(&[c.film.state()]);
            w.put(&c.thermal.temps);
            let n = Rls::<4>::STATE_LEN;
            c.rls.save(&mut w.out[w.i..w.i + n])?;
            w.i += n;
            w.put(&[c.run as f64, c.n_pending as f64]);
            for r in &c.pending {
                w.put(r);
            }
            w.put(c.info.as_slice());
            w.put(&[c.n_eff]);
            w.put(&c.bins);
            w.put(&[c.s_lo, c.s_hi, c.res2, c.yabs]);
            w.put(&[if c.valid { 1.0 } else { 0.0 }, c.cond, c.torque]);
            w.put(&[c.windows as f64]);
            for a in &c.alt {
                let n = Constrained::<4>::STATE_LEN;
                a.save(&mut w.out[w.i..w.i + n]);
                w.i += n;
            }
            w.put(&c.alt_res2);
            w.put(c.win_info.as_slice());
            w.put(&[c.win_st, c.win_n]);
            w.put(&c.reduced.map(|b| if b { 1.0 } else { 0.0 }));
        }
        Ok(())
    }

    /// Restores a state written by [`OnlineEstimator::save`] with the same configuration.
    pub fn restore(&mut self, s: &[f64]) -> Result<(), EstimError> {
        if s.len() < Self::STATE_LEN {
            return Err(EstimError::Config(format!(
                "online state needs {} values",
                Self::STATE_LEN
            )));
        }
        let mut r = Reader { s, i: 0 };
        self.svf_we.set_state(r.get2());
        self.svf_w1.set_state(r.get2());
        self.svf_w2.set_state(r.get2());
        self.engine.set_state([r.get(), r.get(), r.get()]);
        self.initialized = r.get() != 0.0;
        for c in &mut self.c {
            c.svf_z.set_state(r.get2());
            for f in &mut c.svf_phi {
                f.set_state(r.get2());
            }
            c.svf_p.set_state(r.get2());
            c.film.set_state(r.get());
            c.thermal.temps = r.get2();
            let n = Rls::<4>::STATE_LEN;
            c.rls.restore(&r.s[r.i..r.i + n])?;
            r.i += n;
            c.run = r.get() as usize;
            c.n_pending = (r.get() as usize).min(MAX_PENDING);
            for row in c.pending.iter_mut() {
                for v in row.iter_mut() {
                    *v = r.get();
                }
            }
            for v in c.info.as_mut_slice() {
                *v = r.get();
            }
            c.n_eff = r.get();
            for b in &mut c.bins {
                *b = r.get();
            }
            c.s_lo = r.get();
            c.s_hi = r.get();
            c.res2 = r.get();
            c.yabs = r.get();
            c.valid = r.get() != 0.0;
            c.cond = r.get();
            c.torque = r.get();
            c.windows = r.get().max(0.0) as u64;
            for a in &mut c.alt {
                let n = Constrained::<4>::STATE_LEN;
                a.restore(&r.s[r.i..r.i + n])?;
                r.i += n;
            }
            for v in &mut c.alt_res2 {
                *v = r.get();
            }
            for v in c.win_info.as_mut_slice() {
                *v = r.get();
            }
            c.win_st = r.get();
            c.win_n = r.get();
            c.reduced = [r.get() != 0.0, r.get() != 0.0];
        }
        Ok(())
    }
}

struct Writer<'a> {
    out: &'a mut [f64],
    i: usize,
}
impl Writer<'_> {
    fn put(&mut self, v: &[f64]) {
        self.out[self.i..self.i + v.len()].copy_from_slice(v);
        self.i += v.len();
    }
}
struct Reader<'a> {
    s: &'a [f64],
    i: usize,
}
impl Reader<'_> {
    fn get(&mut self) -> f64 {
        self.i += 1;
        self.s[self.i - 1]
    }
    fn get2(&mut self) -> [f64; 2] {
        [self.get(), self.get()]
    }
}

/// One window end of a replay: time and the estimate of the replayed clutch after it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowEnd {
    pub t: f64,
    pub estimate: ClutchEstimate,
}

/// Result of [`replay`].
#[derive(Debug, Clone, PartialEq)]
pub struct Replay {
    /// estimate of the replayed clutch after the last window end (None: no window ended)
    pub last: Option<WindowEnd>,
    /// every window end, in time order
    pub windows: Vec<WindowEnd>,
    /// the estimate at the end of the log
    pub at_end: ClutchEstimate,
}

/// Runs the online estimator over a logged run (the controller's view, tick by tick) and
/// records clutch `clutch`'s estimate at each window end. `spark_default` [deg] is used when
/// the log has no `eng_spark_adv`. The log period must equal `cfg.h` (it is taken from the log).
pub fn replay(
    sig: &super::offline::Signals,
    clutch: u8,
    mut cfg: OnlineConfig,
    spark_default: f64,
) -> Result<Replay, EstimError> {
    let k = match clutch {
        1 => 0,
        2 => 1,
        _ => {
            return Err(EstimError::Config(format!(
                "clutch must be 1 or 2, got {clutch}"
            )))
        }
    };
    let n = sig.t.len();
    if n == 0 {
        return Err(EstimError::TooFewSamples {
            needed: 1,
            got: 0,
            what: "log rows".into(),
        });
    }
    cfg.h = sig.h;
    let mut est = OnlineEstimator::new(cfg)?;
    let mut windows = Vec::new();
    let mut was_in = false;
    let mut last_out = None;
    for i in 0..n {
        let u = OnlineInputs {
            eng_speed: sig.w_e[i],
            dct_w_in1: sig.w_1[i],
            dct_w_in2: sig.w_2[i],
            hyd_p_c1: sig.p_1[i],
            hyd_p_c2: sig.p_2[i],
            hyd_p_line: sig.p_line[i],
            eng_p_man: sig.p_man[i],
            oil_t: sig.t_oil[i],
            eng_spark_adv: sig.spark.as_ref().map_or(spark_default, |s| s[i]),
        };
        let o = est.step(&u);
        let c = o.clutch[k];
        if was_in && !c.in_window {
            windows.push(WindowEnd {
                t: sig.t[i],
                estimate: c,
            });
        }
        was_in = c.in_window;
        last_out = Some(c);
    }
    let at_end = last_out.ok_or_else(|| EstimError::TooFewSamples {
        needed: 1,
        got: 0,
        what: "log rows".into(),
    })?;
    if was_in {
        windows.push(WindowEnd {
            t: sig.t[n - 1],
            estimate: at_end,
        });
    }
    Ok(Replay {
        last: windows.last().copied(),
        windows,
        at_end,
    })
}
