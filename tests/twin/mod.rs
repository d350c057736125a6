//! Shared by the estimator integration tests: a synthetic "model twin" launch log.
//!
//! A launch of clutch K1 simulated with the nominal drum-side balance
//! `J_e ω̇_e = T_e − T_pump − T_c1` and a rigid vehicle `(J_1 + J_v/R_1²) ω̇_1 = T_c1 − T_L/R_1`,
//! where `T_c1` follows the Stribeck law with **known** parameters (2.4) times the nominal
//! temperature factor on the contact force of the nominal film model, plus the nominal viscous
//! torque at the surface temperature of the nominal thermal model. 1 kHz, ends at lock-up.
#![allow(dead_code)]

use std::path::PathBuf;

use dct::estimation::friction_model::{oil_viscosity, ClutchNominal, FilmModel, ThermalModel};
use dct::estimation::stribeck::StribeckParams;
use dct::estimation::torque::{DrivelineNominal, EngineNominal, EngineTorqueEstimator};

pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("dct-estimate-test-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d.join(name)
}

/// Deterministic N(0,1) (xorshift + Box–Muller).
pub struct Gauss(pub u64);
impl Gauss {
    pub fn next(&mut self) -> f64 {
        let mut u = || {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        };
        let (a, b) = (u(), u());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

pub struct Twin {
    /// column names and rows
    pub names: Vec<String>,
    pub rows: Vec<Vec<f64>>,
}

/// Launch of K1 with friction `theta` at `T_ref` (κ_v = `theta.kappa_v`), 1 kHz, ending at
/// lock-up. The last column, `clu1_T_surf`, is the twin's surface temperature (truth only).
/// `noise`: (speed σ rad/s, pressure σ Pa, seed).
pub fn launch_twin(theta: StribeckParams, noise: Option<(f64, f64, u64)>) -> Twin {
    launch_twin_clutch(theta, noise, ClutchNominal::k1())
}

/// [`launch_twin`] with the clutch `c1` in place of the nominal K1 (a unit's spring, seal, ...).
pub fn launch_twin_clutch(
    theta: StribeckParams,
    noise: Option<(f64, f64, u64)>,
    c1: ClutchNominal,
) -> Twin {
    let h = 1e-3;
    let e = EngineNominal::default();
    let d = DrivelineNominal::default();
    let r1 = d.ratios[0];
    let j_eq = d.j_1 + d.j_v / (r1 * r1);
    let (p_line, t_oil, spark, p_man) = (12e5, 353.15, 20.0, 0.75e5);
    let mut eng = EngineTorqueEstimator::new(e);
    let mut film = FilmModel::new(c1);
    let mut thermal = ThermalModel::new(c1, t_oil);
    let (mut w_e, mut w_1) = (120.0, 0.0);
    let mut rows = Vec::new();
    let mut g = noise.map(|(_, _, s)| Gauss(s.wrapping_mul(2654435761) | 1));
    for k in 0..3000 {
        let t = k as f64 * h;
        // pressure: fill to 1.8 bar in 0.1 s, then 1.8 -> 4.5 bar over 1.0 s
        let p = if t < 0.1 {
            18e5 * t
        } else {
            1.8e5 + 2.7e5 * ((t - 0.1) / 1.0).min(1.0)
        };
        if w_e - w_1 < 0.3 {
            break; // lock-up: the log ends
        }
        let mut row = vec![
            t,
            w_e,
            w_1,
            w_e,
            w_1 / r1,
            p,
            0.0,
            p_line,
            p_man,
            t_oil,
            spark,
            thermal.temps[0],
        ];
        if let (Some(g), Some((sw, sp, _))) = (g.as_mut(), noise) {
            for col in [1usize, 2, 3, 4] {
                row[col] += sw * g.next() * if col == 4 { 1.0 / r1 } else { 1.0 };
            }
            for col in [5usize, 6] {
                row[col] += sp * g.next();
            }
        }
        rows.push(row);
        // advance one period: engine torque and film held over the period
        let t_e = eng.update(p_man, w_e, spark, h);
        let t_p = e.pump_torque(p_line, w_e);
        let o = film.step(p, p_line, w_e, thermal.temps[0], h);
        let (mu_oil, _) = oil_viscosity(thermal.temps[0]);
        let mut p_fric = 0.0;
        let sub = 20;
        for _ in 0..sub {
            let s = w_e - w_1;
            let tc = c1.n_s
                * c1.r_m()
                * theta.mu(s)
                * c1.temp_factor(thermal.temps[0])
                * o.f_contact.max(0.0)
                + theta.kappa_v * c1.viscous_gain(o.h, mu_oil, s.abs()) * s;
            let tl = d.road_load(w_1 / r1) / r1;
            w_e += h / sub as f64 * (t_e - t_p - tc) / d.j_e;
            w_1 += h / sub as f64 * (tc - tl) / j_eq;
            p_fric += tc * s / sub as f64;
        }
        thermal.step(p_fric, t_oil, h);
    }
    let names = [
        "time",
        "eng_speed",
        "dct_w_in1",
        "dct_w_in2",
        "dct_w_diff",
        "hyd_p_c1",
        "hyd_p_c2",
        "hyd_p_line",
        "eng_p_man",
        "oil_T",
        "eng_spark_adv",
        "clu1_T_surf",
    ];
    Twin {
        names: names.iter().map(|s| s.to_string()).collect(),
        rows,
    }
}

impl Twin {
    pub fn csv(&self, quoted: bool) -> String {
        let mut s = String::new();
        let hdr: Vec<String> = self
            .names
            .iter()
            .map(|n| {
                if quoted {
                    format!("\"{n}\"")
                } else {
                    n.clone()
                }
            })
            .collect();
        s += &hdr.join(",");
        s += ",clu1_T,note\n"; // extra columns: truth placeholder (NaN) and text, both ignored
        for r in &self.rows {
            let cells: Vec<String> = r.iter().map(|v| format!("{v:.17e}")).collect();
            s += &cells.join(",");
            s += ",nan,abc\n";
        }
        s
    }
    pub fn write(&self, name: &str) -> PathBuf {
        let p = tmp(name);
        std::fs::write(&p, self.csv(true)).unwrap();
        p
    }
    pub fn col(&self, name: &str) -> usize {
        self.names.iter().position(|n| n == name).unwrap()
    }
}
