//! Simplified dynamic clutch friction model inside the estimator —
//! estimation-and-control.md §3.5 (nominal film constants; plant-model §4.6 values).
//!
//! Per clutch, one state: the mean film separation `h` of an interface. Piston travel
//! `x_p = N_s (h_open − h)`, `h_open = h_kiss + x_kiss/N_s`.
//! * applied force `F_a = p A_p + F_cf(ω_e) − F_rs0 − k_rs x_p` (the spec's `A_p (P − P_kp)⁺`
//!   with the return-spring rate and the nominal centrifugal apply force
//!   `F_cf = (1 − k_bal) π ρ ω_e² [¼(r_po⁴ − r_pi⁴) − ½ r_0² (r_po² − r_pi²)]` kept);
//! * lumped contact law `F_c(h) = K_c ((h_c − h)/h_c)^m` for `h < h_c` (power law fitted once to
//!   the plant's Greenwood–Williamson law: K1 `K_c` = 9786 N, `h_c` = 41.3 µm, `m` = 8.02;
//!   K2 6893 N, 39.5 µm, 7.46; 1–2 % in `h` over 100…6000 N);
//! * open pack (`x_p < x_kiss`, `h > h_kiss`): the stroke is flow-limited as in the plant's
//!   actuation (plant-model §6.2): `A_p ẋ_p = u C_d A_max √(2 Δp/ρ)`, `Δp = p_L − p` filling,
//!   `p` draining, with the valve opening inferred from the measured chamber pressure,
//!   `u = clamp(F_a/F_seal, −1, 1)` (a moving piston's chamber reads `(F_rs ± F_seal − F_cf)/A_p`,
//!   so `F_a = ±F_seal` at full opening). [R: a force balance cannot be used there: the reading
//!   of a draining chamber is the seal-friction edge of the balance at any speed, and the
//!   estimator's retracting piston stalled just above the kiss point while the plant's drained
//!   at 6 mm/s; the released clutch's drag was then over-estimated 3-4 times (8 N·m).]
//!   An explicit step, clamped at `h_kiss` (in the pack the force balance takes over);
//! * squeeze film, engagement direction: `F_a − F_c = F_h (+ seal)`, `−ḣ = ẋ_p/N_s`,
//!   `ẋ_p = dz(F_a − F_c, F_seal)/(b_p + C_sq(h)/N_s)`,
//!   `C_sq = 3π μ_oil G_a/(2 k_g [φ_x h³ + 12 Φ d_l])` — the spec's
//!   `dh/dt = −h³(F_a − F_c)/(C_sq μ_oil)` with the lining-permeability term `12Φd_l` and the
//!   seal friction added [R: without them the film dynamics are an order of magnitude too fast
//!   at the 5–10 µm films of the engaged regime]. Integrated by backward Euler (bisection; the
//!   film is stiff at 1 ms);
//! * viscous torque `T_vis = κ_v · C_v μ_oil |Δω| f_ae/(h + δ_sh)`,
//!   `C_v = N_s (1 − f_g) π (r_o⁴ − r_i⁴)/2`, open-pack aeration `f_ae` as plant-model §4.6;
//! * contact torque `T_con = N_s R_m μ(|Δω|) F_c`;
//! * regimes: squeeze `F_c < 0.1 F_a`, contact `F_c ≥ 0.9 F_a`, transition otherwise.
//!
//! Oil viscosity: Walther/ASTM D341 `log₁₀log₁₀(ν + 0.7) = A_W − B_W log₁₀ T` (ν mm²/s),
//! `ρ = ρ₁₅ [1 − α_ρ (T − 288.15)]`, `μ_oil = ρ ν` (plant-model §4.6).

use std::f64::consts::PI;

use super::EstimError;

/// Dynamic oil viscosity [Pa·s] and density [kg/m³] at temperature `t` [K].
pub fn oil_viscosity(t: f64) -> (f64, f64) {
    let (a_w, b_w) = (7.9319, 3.1044);
    let nu_mm2 = 10f64.powf(10f64.powf(a_w - b_w * t.log10())) - 0.7;
    let rho = 860.0 * (1.0 - 6.5e-4 * (t - 288.15));
    (rho * nu_mm2 * 1e-6, rho)
}

/// Nominal clutch constants (plant-model §4.6 tables; power-law contact fit above).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutchNominal {
    pub n_s: f64,
    pub r_i: f64,
    pub r_o: f64,
    pub a_p: f64,
    pub r_pi: f64,
    pub r_po: f64,
    pub r_0: f64,
    pub k_bal: f64,
    pub f_rs0: f64,
    pub k_rs: f64,
    pub x_kiss: f64,
    pub h_kiss: f64,
    pub b_p: f64,
    pub f_seal: f64,
    pub sigma: f64,
    pub perm: f64,
    pub d_l: f64,
    pub k_g: f64,
    pub f_g: f64,
    pub delta_sh: f64,
    pub w_ae: f64,
    pub n_ae: f64,
    /// power-law contact constants `K_c` [N], `h_c` [m], `m`
    pub k_c: f64,
    pub h_c: f64,
    pub m_c: f64,
    /// thermal nodes: surface capacity [J/K], surface→pack resistance [K/W], pack capacity
    /// [J/K], pack→oil conductance [W/K] (cooling flow not modelled: `G_cool = G_0`)
    pub c_s: f64,
    pub r_s: f64,
    pub c_pk: f64,
    pub g_0: f64,
    /// friction temperature coefficient [1/K] and reference [K] of the plant's μ family
    /// (plant-model §4.6: `μ_a = μ(ω)·[1 + k_T (T_s − T_ref)]`)
    pub k_t: f64,
    pub t_ref: f64,
    /// valve flow area `C_d A_max` of the clutch pressure valve [m²] (plant-model §6.2 reduced
    /// actuation: 0.70 × 3.0e-6): the open-pack stroke is flow-limited (see [`FilmModel`])
    pub a_flow: f64,
}

impl ClutchNominal {
    /// K1 (outer, odd gears).
    pub fn k1() -> Self {
        ClutchNominal {
            n_s: 8.0,
            r_i: 0.088,
            r_o: 0.108,
            a_p: 6.0e-3,
            r_pi: 0.101,
            r_po: 0.110,
            r_0: 0.040,
            k_bal: 0.96,
            f_rs0: 800.0,
            k_rs: 1.0e5,
            x_kiss: 1.2e-3,
            h_kiss: 50e-6,
            b_p: 300.0,
            f_seal: 30.0,
            sigma: 8.41e-6,
            perm: 4e-12,
            d_l: 1.0e-3,
            k_g: 1.0,
            f_g: 0.35,
            delta_sh: 10e-6,
            w_ae: 100.0,
            n_ae: 1.0,
            k_c: 9786.0,
            h_c: 41.3e-6,
            m_c: 8.02,
            c_s: 100.0,
            r_s: 2.0e-3,
            c_pk: 1000.0,
            g_0: 20.0,
            k_t: -1.0e-3,
            t_ref: 353.0,
            a_flow: 0.70 * 3.0e-6,
        }
    }
    /// K2 (inner, even gears).
    pub fn k2() -> Self {
        ClutchNominal {
            n_s: 10.0,
            r_i: 0.066,
            r_o: 0.085,
            r_pi: 0.0787,
            r_po: 0.090,
            f_rs0: 500.0,
            k_rs: 5.0e4,
            x_kiss: 1.4e-3,
            f_seal: 25.0,
            k_c: 6893.0,
            h_c: 39.5e-6,
            m_c: 7.46,
            c_s: 90.0,
            r_s: 2.5e-3,
            c_pk: 900.0,
            ..Self::k1()
        }
    }
    /// Clutch 1 or 2.
    pub fn for_clutch(k: u8) -> Result<Self, EstimError> {
        match k {
            1 => Ok(Self::k1()),
            2 => Ok(Self::k2()),
            _ => Err(EstimError::Config(format!(
                "clutch must be 1 or 2, got {k}"
            ))),
        }
    }
    /// Temperature factor `1 + k_T (T_s − T_ref)` of the friction coefficient.
    pub fn temp_factor(&self, t_s: f64) -> f64 {
        1.0 + self.k_t * (t_s - self.t_ref)
    }
    /// Mean friction radius `R_m = r_eff = ⅔(r_o³ − r_i³)/(r_o² − r_i²)`.
    pub fn r_m(&self) -> f64 {
        2.0 / 3.0 * (self.r_o.powi(3) - self.r_i.powi(3)) / (self.r_o.powi(2) - self.r_i.powi(2))
    }
    /// `C_v = N_s (1 − f_g) π (r_o⁴ − r_i⁴)/2`.
    pub fn c_v(&self) -> f64 {
        self.n_s * (1.0 - self.f_g) * PI * (self.r_o.powi(4) - self.r_i.powi(4)) / 2.0
    }
    /// `G_a = R_4 − (r_o² − r_i²)²/ln(r_o/r_i)`.
    pub fn g_a(&self) -> f64 {
        let d2 = self.r_o.powi(2) - self.r_i.powi(2);
        self.r_o.powi(4) - self.r_i.powi(4) - d2 * d2 / (self.r_o / self.r_i).ln()
    }
    /// Separation of the released pack.
    pub fn h_open(&self) -> f64 {
        self.h_kiss + self.x_kiss / self.n_s
    }
    /// Kiss-point pressure `(F_rs0 + k_rs x_kiss)/A_p` [Pa].
    pub fn p_kiss(&self) -> f64 {
        (self.f_rs0 + self.k_rs * self.x_kiss) / self.a_p
    }
    /// Power-law contact force at separation `h`.
    pub fn contact_force(&self, h: f64) -> f64 {
        if h >= self.h_c {
            0.0
        } else {
            self.k_c * ((self.h_c - h.max(0.0)) / self.h_c).powf(self.m_c)
        }
    }
    /// Centrifugal apply-chamber force at drum speed `w_e`, oil density `rho`.
    pub fn centrifugal_force(&self, w_e: f64, rho: f64) -> f64 {
        (1.0 - self.k_bal)
            * PI
            * rho
            * w_e
            * w_e
            * (0.25 * (self.r_po.powi(4) - self.r_pi.powi(4))
                - 0.5 * self.r_0.powi(2) * (self.r_po.powi(2) - self.r_pi.powi(2)))
    }
    /// Applied force after the return spring at separation `h`.
    pub fn applied_force(&self, p: f64, w_e: f64, rho: f64, h: f64) -> f64 {
        let x_p = (self.n_s * (self.h_open() - h)).max(0.0);
        p * self.a_p + self.centrifugal_force(w_e, rho) - self.f_rs0 - self.k_rs * x_p
    }
    /// Viscous regressor `g = C_v μ_oil f_ae/(h + δ_sh)` [N·m·s/rad], so `T_vis = κ_v g |Δω|`.
    pub fn viscous_gain(&self, h: f64, mu_oil: f64, slip_abs: f64) -> f64 {
        let h_open = self.h_open();
        let w_o = ((h - self.h_kiss) / (h_open - self.h_kiss)).clamp(0.0, 1.0);
        let f_ae = if slip_abs > 0.0 {
            1.0 - w_o * (1.0 - (self.w_ae / slip_abs).powf(self.n_ae).min(1.0))
        } else {
            1.0
        };
        self.c_v() * mu_oil * f_ae / (h + self.delta_sh)
    }
}

/// Nominal two-node thermal model of a pack (plant-model §4.6 "simplified thermal model"):
/// `C_s Ṫ_s = P − (T_s − T_pk)/R_s`, `C_pk Ṫ_pk = (T_s − T_pk)/R_s − G_0 (T_pk − T_oil)`,
/// driven by the *estimated* friction power `P = |T̂_c Δω|`. The film viscosity is taken at
/// `T̂_s` [R: the plant shears the film at the surface temperature, which rises 10–15 K in a
/// launch; with the sump temperature the viscous torque is 20–30 % high at the end of a
/// window]. Backward Euler (2×2 linear solve), allocation-free.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ThermalModel {
    pub nominal: ClutchNominal,
    /// `[T_s, T_pk]` [K]
    pub temps: [f64; 2],
}

impl ThermalModel {
    /// Both nodes at `t0` [K].
    pub fn new(nominal: ClutchNominal, t0: f64) -> Self {
        ThermalModel {
            nominal,
            temps: [t0, t0],
        }
    }
    /// Advances by `dt` with friction power `power` [W] and sump temperature `t_oil`; returns T_s.
    pub fn step(&mut self, power: f64, t_oil: f64, dt: f64) -> f64 {
        let c = &self.nominal;
        let (a, b) = (c.c_s / dt, c.c_pk / dt);
        let gs = 1.0 / c.r_s;
        // [a + gs, −gs; −gs, b + gs + G0] [Ts; Tpk] = [a Ts + P; b Tpk + G0 Toil]
        let (m11, m12, m21, m22) = (a + gs, -gs, -gs, b + gs + c.g_0);
        let r1 = a * self.temps[0] + power.max(0.0);
        let r2 = b * self.temps[1] + c.g_0 * t_oil;
        let det = m11 * m22 - m12 * m21;
        self.temps = [(r1 * m22 - m12 * r2) / det, (m11 * r2 - m21 * r1) / det];
        self.temps[0]
    }
}

/// Engagement regime of a sample (§3.5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Regime {
    /// `F_c < 0.1 F_a` (or no apply force): torque is viscous.
    Squeeze,
    /// `F_c ≥ 0.9 F_a`: contact; samples feed the μ fit.
    Contact,
    /// in between: excluded.
    Transition,
}

/// Output of one film-model step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilmOutput {
    /// applied force after the spring `F_a` [N]
    pub f_apply: f64,
    /// contact force `F_c` [N]
    pub f_contact: f64,
    /// separation `h` [m]
    pub h: f64,
    pub regime: Regime,
}

/// The estimator's film state for one clutch. Allocation-free `step`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilmModel {
    pub nominal: ClutchNominal,
    h: f64,
    /// lower separation bound (piston stop) [m]
    h_min: f64,
}

impl FilmModel {
    pub fn new(nominal: ClutchNominal) -> Self {
        FilmModel {
            nominal,
            h: nominal.h_open(),
            h_min: 0.05e-6,
        }
    }
    pub fn h(&self) -> f64 {
        self.h
    }
    /// Serialization of the one state.
    pub fn state(&self) -> f64 {
        self.h
    }
    pub fn set_state(&mut self, h: f64) {
        self.h = h;
    }

    /// The in-pack piston rate `ẋ_p(h)` [m/s] at pressure `p`, drum speed `w_e` and oil
    /// `mu_oil`, `rho` held (force balance over the seal friction, divided by the piston's and
    /// the film's squeeze damping). The terms that do not depend on `h` are formed once here,
    /// in the same operations as `applied_force` and the squeeze term, so the rate's value is
    /// the same to the bit; the bisection of `step` calls it ~60 times a step.
    fn piston_rate(&self, p: f64, w_e: f64, mu_oil: f64, rho: f64) -> impl Fn(f64) -> f64 {
        let c = self.nominal;
        // applied_force = p A_p + F_cf − F_rs0 − k_rs x_p, left to right
        let f_base = p * c.a_p + c.centrifugal_force(w_e, rho) - c.f_rs0;
        let h_open = c.h_open();
        let squeeze = 3.0 * PI * mu_oil * c.g_a();
        let leak = 12.0 * c.perm * c.d_l;
        move |h: f64| {
            let x_p = (c.n_s * (h_open - h)).max(0.0);
            let y = f_base - c.k_rs * x_p - c.contact_force(h);
            let dz = y.signum() * (y.abs() - c.f_seal).max(0.0);
            let hh = h.max(0.0);
            let big_h = hh / c.sigma;
            let phi_x = 1.0 - 0.9 * (-0.56 * big_h.max(0.5)).exp();
            let c_sq = squeeze / (2.0 * c.k_g * (phi_x * hh.powi(3) + leak));
            dz / (c.b_p + c_sq / c.n_s)
        }
    }

    /// Open-pack piston rate ẋ_p [m/s] (flow-limited, module doc) at separation `h`.
    fn open_pack_rate(&self, h: f64, p: f64, p_line: f64, w_e: f64, rho: f64) -> f64 {
        let c = &self.nominal;
        let u = (c.applied_force(p, w_e, rho, h) / c.f_seal).clamp(-1.0, 1.0);
        let dp = if u > 0.0 { p_line - p } else { p };
        u * c.a_flow * (2.0 * dp.max(0.0) / rho).sqrt() / c.a_p
    }

    /// Advances the film by `dt` with pressure `p` [Pa], line pressure `p_line` [Pa], drum
    /// speed `w_e` and film temperature `t_film` [K] (the estimated surface temperature; the
    /// sump temperature without a thermal model) held; returns the forces and regime at the
    /// new state. Open pack: explicit flow-limited stroke; in the pack: backward Euler.
    pub fn step(&mut self, p: f64, p_line: f64, w_e: f64, t_film: f64, dt: f64) -> FilmOutput {
        let (mu_oil, rho) = oil_viscosity(t_film);
        let (lo0, hi0) = (self.h_min, self.nominal.h_open());
        let h_old = self.h.clamp(lo0, hi0);
        let n_s = self.nominal.n_s;
        let h_kiss = self.nominal.h_kiss;
        if h_old > h_kiss {
            let v = self.open_pack_rate(h_old, p, p_line, w_e, rho);
            self.h = (h_old - dt * v / n_s).clamp(h_kiss, hi0);
            return self.output(p, w_e, rho);
        }
        // residual r(h) = h − h_old + dt ẋ_p(h)/N_s; bracket on [h_min, h_open]
        let rate = self.piston_rate(p, w_e, mu_oil, rho);
        let r = |h: f64| h - h_old + dt * rate(h) / n_s;
        let (r_lo, r_hi) = (r(lo0), r(hi0));
        let h_new = if r_lo >= 0.0 {
            lo0
        } else if r_hi <= 0.0 {
            hi0
        } else {
            let (mut lo, mut hi) = (lo0, hi0);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if r(mid) < 0.0 {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        };
        self.h = h_new;
        self.output(p, w_e, rho)
    }

    /// Quasi-static equilibrium (film settled, `F_c = F_a − F_seal` in the apply direction).
    /// `p_line` feeds the open-pack stroke.
    pub fn settle(&mut self, p: f64, p_line: f64, w_e: f64, t_film: f64) -> FilmOutput {
        for _ in 0..2000 {
            self.step(p, p_line, w_e, t_film, 1e-3);
        }
        let (_, rho) = oil_viscosity(t_film);
        self.output(p, w_e, rho)
    }

    fn output(&self, p: f64, w_e: f64, rho: f64) -> FilmOutput {
        let c = &self.nominal;
        let f_apply = c.applied_force(p, w_e, rho, self.h);
        let mut f_contact = c.contact_force(self.h);
        if self.h <= self.h_min * (1.0 + 1e-9) {
            f_contact = f_contact.max(f_apply - c.f_seal); // the stop carries the rest
        }
        let regime = if f_apply <= 0.0 || f_contact < 0.1 * f_apply {
            Regime::Squeeze
        } else if f_contact >= 0.9 * f_apply {
            Regime::Contact
        } else {
            Regime::Transition
        };
        FilmOutput {
            f_apply,
            f_contact,
            h: self.h,
            regime,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn oil_viscosity_matches_plant_spec_values() {
        // plant-model §4.6: 27.9 mPa·s (40 °C), 8.7 (80 °C), 5.7 (100 °C)
        for (tc, want) in [(40.0, 27.9e-3), (80.0, 8.7e-3), (100.0, 5.7e-3)] {
            let (mu, _) = oil_viscosity(273.15 + tc);
            assert!((mu / want - 1.0).abs() < 0.02, "{tc} °C: {mu}");
        }
    }

    #[test]
    fn derived_clutch_values_match_plant_spec() {
        let (k1, k2) = (ClutchNominal::k1(), ClutchNominal::k2());
        assert!((k1.r_m() - 0.0983).abs() < 5e-5 && (k2.r_m() - 0.0759).abs() < 5e-5);
        assert!((k1.p_kiss() - 1.53e5).abs() < 0.01e5 && (k2.p_kiss() - 0.95e5).abs() < 0.01e5);
        assert!(
            (k1.g_a() / 1.046e-6 - 1.0).abs() < 0.01 && (k2.g_a() / 6.91e-7 - 1.0).abs() < 0.01
        );
        // open drag at 100 rad/s, 80 °C: 2.6 N·m (K1), 1.5 N·m (K2)
        let (mu, _) = oil_viscosity(353.15);
        let d1 = k1.viscous_gain(k1.h_open(), mu, 100.0) * 100.0;
        let d2 = k2.viscous_gain(k2.h_open(), mu, 100.0) * 100.0;
        assert!(
            (d1 - 2.6).abs() < 0.1 && (d2 - 1.5).abs() < 0.1,
            "{d1} {d2}"
        );
    }

    #[test]
    fn equilibrium_film_matches_plant_spec_derived_values() {
        // plant-model §4.6 derived: K1 h = 7.4 µm at 5 bar, 3.3 µm at 10 bar (GW law; the
        // power-law fit here is within a few %). K_bal effect neglected there: use ω_e = 0.
        for (p_bar, h_want) in [(5.0, 7.4e-6), (10.0, 3.3e-6)] {
            let mut f = FilmModel::new(ClutchNominal::k1());
            let o = f.settle(p_bar * 1e5, 20e5, 0.0, 353.15);
            assert!((o.h / h_want - 1.0).abs() < 0.06, "{p_bar} bar: h {}", o.h);
            assert_eq!(o.regime, Regime::Contact);
            // settled: F_c = F_a − F_seal (seal holds the rest) within the seal band
            assert!((o.f_apply - o.f_contact) >= -1e-6 && (o.f_apply - o.f_contact) <= 30.0 + 1e-6);
        }
    }

    #[test]
    fn thermal_model_steady_state_and_time_constant() {
        // constant power P: steady T_pk = T_oil + P/G_0, T_s = T_pk + P R_s
        let c = ClutchNominal::k1();
        let mut m = ThermalModel::new(c, 353.0);
        for _ in 0..2_000_000 {
            m.step(1000.0, 353.0, 1e-2);
        }
        assert!((m.temps[1] - (353.0 + 1000.0 / 20.0)).abs() < 1e-6);
        assert!((m.temps[0] - (m.temps[1] + 1000.0 * 2e-3)).abs() < 1e-6);
        // difference mode for t ≪ C_pk/G_0 (G_0 negligible): d(T_s − T_pk)/dt =
        // P/C_s − (T_s − T_pk)(1/C_s + 1/C_pk)/R_s, so T_s − T_pk = P R_s C_pk/(C_s + C_pk)·(1 − e^{−t/τ}),
        // τ = R_s C_s C_pk/(C_s + C_pk)
        let mut m = ThermalModel::new(c, 353.0);
        for _ in 0..2000 {
            m.step(10_000.0, 353.0, 1e-4);
        }
        let rise = m.temps[0] - m.temps[1];
        let tau: f64 = 2e-3 * 100.0 * 1000.0 / 1100.0;
        let want: f64 = 10_000.0 * 2e-3 * 1000.0 / 1100.0 * (1.0 - (-0.2f64 / tau).exp());
        assert!((rise - want).abs() < 0.02, "{rise} vs {want}");
    }

    #[test]
    fn released_pack_stays_open_and_squeeze_regime() {
        let mut f = FilmModel::new(ClutchNominal::k1());
        let o = f.step(0.5e5, 15e5, 200.0, 353.15, 1e-3);
        assert_eq!(o.regime, Regime::Squeeze);
        assert!((o.h - ClutchNominal::k1().h_open()).abs() < 1e-12);
    }

    #[test]
    fn film_lags_a_pressure_step_then_contacts() {
        // squeeze delay: right after a step to 6 bar the film is still thick (squeeze regime),
        // and within 200 ms the contact regime is reached.
        let mut f = FilmModel::new(ClutchNominal::k1());
        let first = f.step(6e5, 15e5, 150.0, 353.15, 1e-3);
        assert_ne!(first.regime, Regime::Contact);
        let mut t_contact = None;
        for k in 1..400 {
            let o = f.step(6e5, 15e5, 150.0, 353.15, 1e-3);
            if o.regime == Regime::Contact && t_contact.is_none() {
                t_contact = Some(k);
            }
        }
        let t = t_contact.expect("contact reached");
        assert!(t > 2 && t < 200, "contact after {t} ms");
    }

    #[test]
    fn open_pack_stroke_follows_the_flow_limited_actuation() {
        // The plant's reduced actuation (plant-model §6.2) drains an open pack at
        // A_p ẋ = −C_d A_max √(2 p_d/ρ) with the chamber at p_d = (F_rs(x) − F_seal − F_cf)/A_p:
        // from x_kiss to the stop in t = 2(√(c + d x_kiss) − √c)/(d K), K = C_d A_max/A_p,
        // c = 2(F_rs0 − F_seal − F_cf)/(A_p ρ), d = 2 k_rs/(A_p ρ). Fed that chamber pressure,
        // the estimator's piston drains with it (it stalled at the seal-friction edge of a force
        // balance before); fed the stroking pressure (F_rs + F_seal − F_cf)/A_p it fills with it.
        let t_oil = 353.15;
        let (_, rho) = oil_viscosity(t_oil);
        for (c, w_e) in [(ClutchNominal::k1(), 300.0), (ClutchNominal::k2(), 300.0)] {
            let f_cf = c.centrifugal_force(w_e, rho);
            assert!(f_cf > 10.0);
            let k = c.a_flow / c.a_p;
            let cc = 2.0 * (c.f_rs0 - c.f_seal - f_cf) / (c.a_p * rho);
            let d = 2.0 * c.k_rs / (c.a_p * rho);
            let t_closed = 2.0 * ((cc + d * c.x_kiss).sqrt() - cc.sqrt()) / (d * k);
            let x_true = |t: f64| {
                // √(c + d x) falls linearly at d K/2
                let r = (cc + d * c.x_kiss).sqrt() - 0.5 * d * k * t;
                ((r * r - cc) / d).max(0.0)
            };
            let mut f = FilmModel::new(c);
            f.set_state(c.h_kiss + 1e-12);
            let dt = 1e-4;
            let n = (1.2 * t_closed / dt) as usize;
            let mut t_stop = None;
            for i in 0..n {
                let t = i as f64 * dt;
                let x = x_true(t);
                let p_d = (c.f_rs0 + c.k_rs * x - c.f_seal - f_cf) / c.a_p;
                let o = f.step(p_d, 15e5, w_e, t_oil, dt);
                let x_est = c.n_s * (c.h_open() - o.h);
                assert!(
                    (x_est - x_true(t + dt)).abs() < 0.01 * c.x_kiss,
                    "{t}: {x_est}"
                );
                if x_est < 1e-9 && t_stop.is_none() {
                    t_stop = Some(t + dt);
                }
            }
            let t_stop = t_stop.expect("drained");
            assert!(
                (t_stop / t_closed - 1.0).abs() < 0.02,
                "{t_stop} vs {t_closed}"
            );
            // filling from the stop at the stroking pressure and a 15 bar line
            let mut f = FilmModel::new(c);
            let mut x = 0.0;
            for _ in 0..2000 {
                let p_f = (c.f_rs0 + c.k_rs * x + c.f_seal - f_cf) / c.a_p;
                x = (x + dt * k * (2.0 * (15e5 - p_f) / rho).sqrt()).min(c.x_kiss);
                let o = f.step(p_f, 15e5, w_e, t_oil, dt);
                let x_est = c.n_s * (c.h_open() - o.h);
                assert!((x_est - x).abs() < 0.01 * c.x_kiss, "{x_est} vs {x}");
            }
        }
    }
}
