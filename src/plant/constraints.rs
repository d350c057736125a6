//! Lock constraints of the DCT's rotating bodies (plant-model §4.3) and the Karnopp
//! selection of stuck friction elements (§4.5).
//!
//! Bodies `u = [ω_e, ω_1, ω_2, ω_d]` (engine + drum, input shafts 1 and 2, differential
//! carrier) with inertias `M = diag(J_e, J_1, J_2, J_d)` and non-constraint torques `f`.
//! Active constraints are rows `g` of `G`: a stuck clutch c, `ω_e − ω_s(c) = 0`
//! (`g = e_e − e_s`); an engaged dog of gear k on shaft s, `ω_s − R_k ω_d = 0`
//! (`g = e_s − R_k e_d`); a body held at rest (`g = e_b`, the engine's no-reverse limit).
//!
//! `M u̇ = f + Gᵀλ`, `G u̇ = −β_B G u` (Baumgarte, β_B = 1/τ_B), hence
//! `λ = −(G M⁻¹ Gᵀ)⁻¹ (G M⁻¹ f + β_B G u)`. Physical torques: stuck clutch `T_c = −λ`,
//! dog of gear k `T_syn,k = −i_k λ`.
//!
//! Friction rows carry a torque limit. The Karnopp selection (§4.5 step 4) solves with
//! every candidate row, and while some limited row needs more than its capacity removes
//! the one with the largest ratio |λ|/capacity, which then slips with its capacity in the
//! direction of the torque it could not hold. Redundant rows (linearly dependent on the
//! others) get λ = 0.
//!
//! Dog engagement with residual slip is a plastic impact: velocities are projected onto
//! the new constraint set conserving momentum,
//! `u⁺ = u⁻ − M⁻¹G⁺ᵀ(G⁺M⁻¹G⁺ᵀ)⁻¹G⁺u⁻`, with dissipated energy
//! `ΔE = ½u⁻ᵀMu⁻ − ½u⁺ᵀMu⁺ ≥ 0`.

// Small dense linear algebra reads best with explicit indices.
#![allow(clippy::needless_range_loop)]

/// Number of bodies in the constraint set.
pub const NB: usize = 4;
/// Largest number of rows (two clutches, two dogs, one rest hold).
pub const MAX_ROWS: usize = 5;

/// Body indices into `u`.
pub const E: usize = 0;
pub const S1: usize = 1;
pub const S2: usize = 2;
pub const D: usize = 3;

/// Torque limit of a constraint row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Limit {
    /// A dog: transmits whatever is needed.
    Unlimited,
    /// A friction element holding up to `|λ| ≤ capacity`.
    Symmetric(f64),
    /// A no-reverse hold on a body at rest (`g = e_b`): any forward push, but at most
    /// `capacity` of holding back against a forward drive (λ ≥ −capacity).
    Ratchet(f64),
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub g: [f64; NB],
    pub limit: Limit,
}

impl Row {
    /// Stuck clutch between the drum (engine) and input shaft `shaft` (S1 or S2).
    pub fn clutch(shaft: usize, capacity: f64) -> Row {
        let mut g = [0.0; NB];
        g[E] = 1.0;
        g[shaft] = -1.0;
        Row {
            g,
            limit: Limit::Symmetric(capacity),
        }
    }
    /// Engaged dog of a gear with overall ratio `ratio` on input shaft `shaft`.
    pub fn dog(shaft: usize, ratio: f64) -> Row {
        let mut g = [0.0; NB];
        g[shaft] = 1.0;
        g[D] = -ratio;
        Row {
            g,
            limit: Limit::Unlimited,
        }
    }
    /// Body `body` held at rest by a no-reverse ratchet with static limit `capacity`.
    pub fn ratchet(body: usize, capacity: f64) -> Row {
        let mut g = [0.0; NB];
        g[body] = 1.0;
        Row {
            g,
            limit: Limit::Ratchet(capacity),
        }
    }

    /// Ratio of the needed reaction to the capacity (> 1 means break-away).
    fn overload(&self, lambda: f64) -> f64 {
        match self.limit {
            Limit::Unlimited => 0.0,
            Limit::Symmetric(cap) => lambda.abs() / cap.max(f64::MIN_POSITIVE),
            Limit::Ratchet(cap) => (-lambda) / cap.max(f64::MIN_POSITIVE),
        }
    }

    fn dot(&self, v: &[f64; NB]) -> f64 {
        self.g.iter().zip(v).map(|(a, b)| a * b).sum()
    }
}

/// A fixed-capacity list of rows (no heap allocation on the right-hand-side path).
#[derive(Debug, Clone, Copy)]
pub struct RowSet {
    rows: [Row; MAX_ROWS],
    n: usize,
}

impl Default for RowSet {
    fn default() -> Self {
        RowSet {
            rows: [Row {
                g: [0.0; NB],
                limit: Limit::Unlimited,
            }; MAX_ROWS],
            n: 0,
        }
    }
}

impl RowSet {
    /// Appends a row and returns its position (rows beyond MAX_ROWS are dropped).
    pub fn push(&mut self, row: Row) -> Option<usize> {
        let slot = self.rows.get_mut(self.n)?;
        *slot = row;
        self.n += 1;
        Some(self.n - 1)
    }
    pub fn len(&self) -> usize {
        self.n
    }
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
    pub fn as_slice(&self) -> &[Row] {
        &self.rows[..self.n]
    }
    pub fn get_mut(&mut self, k: usize) -> Option<&mut Row> {
        self.rows[..self.n].get_mut(k)
    }
}

/// Accelerations and reactions of one constraint solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Solution {
    pub accel: [f64; NB],
    /// λ of each row in the order given (0 for redundant rows).
    pub lambda: [f64; MAX_ROWS],
}

/// Solves `A λ = b` for `n ≤ MAX_ROWS` by Gaussian elimination with partial pivoting;
/// rows whose pivot is negligible (dependent constraints) get λ = 0.
fn solve_small(
    a: &mut [[f64; MAX_ROWS]; MAX_ROWS],
    b: &mut [f64; MAX_ROWS],
    n: usize,
) -> [f64; MAX_ROWS] {
    let mut active = [true; MAX_ROWS];
    let scale = (0..n)
        .map(|k| a[k][k].abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let mut perm = [0usize; MAX_ROWS];
    for (k, p) in perm.iter_mut().enumerate() {
        *p = k;
    }
    // elimination on the columns; a negligible pivot marks a dependent row
    for col in 0..n {
        let (mut best, mut best_v) = (col, 0.0);
        for row in col..n {
            if a[row][col].abs() > best_v {
                best_v = a[row][col].abs();
                best = row;
            }
        }
        if best_v <= 1e-12 * scale {
            active[col] = false;
            continue;
        }
        a.swap(col, best);
        b.swap(col, best);
        perm.swap(col, best);
        for row in (col + 1)..n {
            let factor = a[row][col] / a[col][col];
            for c in col..n {
                a[row][c] -= factor * a[col][c];
            }
            b[row] -= factor * b[col];
        }
    }
    let mut x = [0.0; MAX_ROWS];
    for col in (0..n).rev() {
        if !active[col] {
            continue;
        }
        let mut s = b[col];
        for c in (col + 1)..n {
            s -= a[col][c] * x[c];
        }
        x[col] = s / a[col][col];
    }
    x
}

/// Accelerations and reactions for the rows `rows` (all active).
pub fn solve(m: &[f64; NB], f: &[f64; NB], u: &[f64; NB], rows: &[Row], beta: f64) -> Solution {
    let n = rows.len().min(MAX_ROWS);
    let minv: [f64; NB] = std::array::from_fn(|k| 1.0 / m[k]);
    let minv_f: [f64; NB] = std::array::from_fn(|k| minv[k] * f[k]);
    let mut a = [[0.0; MAX_ROWS]; MAX_ROWS];
    let mut b = [0.0; MAX_ROWS];
    for (i, ri) in rows.iter().take(n).enumerate() {
        for (j, rj) in rows.iter().take(n).enumerate() {
            a[i][j] = (0..NB).map(|k| ri.g[k] * minv[k] * rj.g[k]).sum();
        }
        b[i] = -(ri.dot(&minv_f) + beta * ri.dot(u));
    }
    let lambda = solve_small(&mut a, &mut b, n);
    let mut accel = minv_f;
    for (i, r) in rows.iter().take(n).enumerate() {
        for k in 0..NB {
            accel[k] += minv[k] * r.g[k] * lambda[i];
        }
    }
    Solution { accel, lambda }
}

/// Result of the Karnopp selection: which candidate rows stay locked, and for each
/// released friction row the sign of the torque it could not hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    pub locked: [bool; MAX_ROWS],
    /// For released rows: sign of λ at break-away (the kinetic reaction is
    /// `capacity * sign`, applied as an external torque along `g`).
    pub release_sign: [f64; MAX_ROWS],
}

/// Karnopp selection (§4.5): starting from `candidates` (rows inside their bands plus
/// every dog), removes the most overloaded limited row until every remaining row holds.
/// `apply_released(f, row, sign)` must add the kinetic reaction of a released row to `f`.
pub fn select(
    m: &[f64; NB],
    f: &[f64; NB],
    u: &[f64; NB],
    candidates: &[Row],
    beta: f64,
) -> Selection {
    let n = candidates.len().min(MAX_ROWS);
    let mut locked = [false; MAX_ROWS];
    locked[..n].fill(true);
    let mut release_sign = [0.0; MAX_ROWS];
    let mut f_eff = *f;
    for _ in 0..n {
        let mut rows = RowSet::default();
        let mut idx = [0usize; MAX_ROWS];
        for k in (0..n).filter(|k| locked[*k]) {
            idx[rows.len()] = k;
            rows.push(candidates[k]);
        }
        let sol = solve(m, &f_eff, u, rows.as_slice(), beta);
        let worst = idx[..rows.len()]
            .iter()
            .enumerate()
            .map(|(pos, k)| {
                (
                    *k,
                    candidates[*k].overload(sol.lambda[pos]),
                    sol.lambda[pos],
                )
            })
            .filter(|(_, ratio, _)| *ratio > 1.0)
            .max_by(|a, b| a.1.total_cmp(&b.1));
        let Some((k, _, lambda)) = worst else {
            break;
        };
        locked[k] = false;
        let sign = if lambda >= 0.0 { 1.0 } else { -1.0 };
        release_sign[k] = sign;
        let cap = match candidates[k].limit {
            Limit::Symmetric(c) | Limit::Ratchet(c) => c,
            Limit::Unlimited => 0.0,
        };
        for j in 0..NB {
            f_eff[j] += candidates[k].g[j] * cap * sign;
        }
    }
    Selection {
        locked,
        release_sign,
    }
}

/// Plastic impact onto `rows`: the projected velocities and the dissipated energy.
pub fn project(m: &[f64; NB], u: &[f64; NB], rows: &[Row]) -> ([f64; NB], f64) {
    // the same linear system as `solve` with f = 0 and "β G u" replaced by G u per unit time
    let sol = solve(m, &[0.0; NB], u, rows, 1.0);
    let mut u_plus = *u;
    for k in 0..NB {
        // accel = −M⁻¹Gᵀ(GM⁻¹Gᵀ)⁻¹Gu  is exactly the velocity correction
        u_plus[k] += sol.accel[k];
    }
    let ke = |v: &[f64; NB]| 0.5 * (0..NB).map(|k| m[k] * v[k] * v[k]).sum::<f64>();
    (u_plus, ke(u) - ke(&u_plus))
}

#[cfg(test)]
mod tests {
    use super::*;

    const R1: f64 = 3.462 * 4.058;
    const R2: f64 = 2.050 * 4.058;

    /// §4.3 closed form for clutch c stuck on shaft s in gear k, other shaft free.
    #[test]
    fn stuck_clutch_torque_matches_the_closed_form() {
        let (je, j1, j2, jd) = (0.2, 0.01, 0.008, 0.15 + 2.6 + 1525.0 * 0.31 * 0.31);
        let m = [je, j1, j2, jd];
        let t_drive = 150.0; // T_e − T_pump
        let y = -3.57 * R1; // road load referred to the carrier
        let f = [t_drive, 0.0, 0.0, y];
        let u = [10.0, 10.0, 0.0, 10.0 / R1];
        let rows = [Row::clutch(S1, 1e4), Row::dog(S1, R1)];
        let sol = solve(&m, &f, &u, &rows, 0.0);
        let j_out = jd + j1 * R1 * R1;
        let tc_ref = (j_out * t_drive - je * R1 * y) / (j_out + je * R1 * R1);
        let ad_ref = (R1 * t_drive + y) / (j_out + je * R1 * R1);
        let tc = -sol.lambda[0];
        assert!((tc / tc_ref - 1.0).abs() < 1e-12, "{tc} vs {tc_ref}");
        assert!((sol.accel[D] / ad_ref - 1.0).abs() < 1e-12);
        // constraints hold at acceleration level
        let scale = sol.accel[E].abs();
        assert!((sol.accel[E] - sol.accel[S1]).abs() < 1e-12 * scale);
        assert!((sol.accel[S1] - R1 * sol.accel[D]).abs() < 1e-12 * scale);
        // the dog passes T_syn = −i_1 λ: balance on the carrier
        let t_syn = -3.462 * sol.lambda[1];
        assert!((jd * sol.accel[D] - (4.058 * t_syn + y)).abs() < 1e-9);
    }

    #[test]
    fn spec_launch_oracle_check_13() {
        // §10 #13: J_v referred to shaft 1 = 0.766 kg m², T_c ≈ 119.7 N·m for 150 N·m in
        let jv_ref = 0.010 + (0.15 + 2.6 + 1525.0 * 0.31 * 0.31) / (R1 * R1); // m_v = 1525 kg
        assert!((jv_ref - 0.766).abs() < 1e-3, "{jv_ref}");
        let (je, tl) = (0.2, 3.57);
        let tc = (jv_ref * 150.0 + je * tl) / (je + jv_ref);
        assert!((tc - 119.7).abs() < 0.2, "{tc}");
        // the same number from the constraint solver (shaft + carrier lumped on D)
        let jd = 0.15 + 2.6 + 1525.0 * 0.31 * 0.31;
        let m = [je, 0.010, 0.008, jd];
        let f = [150.0, 0.0, 0.0, -tl * R1];
        let sol = solve(
            &m,
            &f,
            &[0.0; NB],
            &[Row::clutch(S1, 1e4), Row::dog(S1, R1)],
            0.0,
        );
        assert!((-sol.lambda[0] / tc - 1.0).abs() < 1e-12);
    }

    #[test]
    fn baumgarte_term_pulls_residual_slip_to_zero() {
        let m = [0.2, 0.01, 0.008, 100.0];
        let u = [100.05, 100.0, 0.0, 100.0 / R1];
        let sol = solve(
            &m,
            &[0.0; NB],
            &u,
            &[Row::clutch(S1, 1e4), Row::dog(S1, R1)],
            100.0,
        );
        // d/dt (ω_e − ω_1) = −β (ω_e − ω_1)
        assert!(((sol.accel[E] - sol.accel[S1]) + 100.0 * 0.05).abs() < 1e-9);
    }

    #[test]
    fn karnopp_selection_releases_the_overloaded_clutch() {
        let m = [0.2, 0.01, 0.008, 100.0];
        let f = [300.0, 0.0, 0.0, -50.0];
        let u = [50.0, 50.0, 30.0, 50.0 / R1];
        let rows = [Row::clutch(S1, 100.0), Row::dog(S1, R1)];
        let sel = select(&m, &f, &u, &rows, 0.0);
        assert!(!sel.locked[0] && sel.locked[1]);
        assert_eq!(sel.release_sign[0], -1.0); // λ = −T_c < 0: clutch drove the shaft
        let rows = [Row::clutch(S1, 1000.0), Row::dog(S1, R1)];
        let sel = select(&m, &f, &u, &rows, 0.0);
        assert!(sel.locked[0] && sel.locked[1]);
    }

    #[test]
    fn tie_up_of_two_dogs_on_one_shaft_stops_the_shaft_and_carrier() {
        let m = [0.2, 0.01, 0.008, 100.0];
        let u = [0.0, 0.0, 0.0, 0.0];
        let f = [0.0, 5.0, 0.0, 20.0];
        let r3 = 1.300 * 4.058;
        let rows = [Row::dog(S1, R1), Row::dog(S1, r3)];
        let sol = solve(&m, &f, &u, &rows, 0.0);
        assert!(sol.accel[S1].abs() < 1e-9 && sol.accel[D].abs() < 1e-9);
        assert!(sol.lambda.iter().all(|l| l.is_finite()));
    }

    #[test]
    fn redundant_rows_are_harmless() {
        let m = [0.2, 0.01, 0.008, 100.0];
        let f = [10.0, 0.0, 0.0, 0.0];
        let rows = [Row::clutch(S1, 1e4), Row::clutch(S1, 1e4)];
        let sol = solve(&m, &f, &[0.0; NB], &rows, 0.0);
        assert!(sol.accel.iter().all(|a| a.is_finite()));
        assert!((sol.accel[E] - sol.accel[S1]).abs() < 1e-12);
        assert!((sol.accel[E] - 10.0 / 0.21).abs() < 1e-9);
    }

    #[test]
    fn dog_impact_conserves_momentum_and_dissipates_energy() {
        let m = [0.2, 0.01, 0.008, 300.0];
        // shaft 2 (free) meets the carrier through gear 2 with 2 rad/s residual slip
        let u = [80.0, 80.0, R2 * 5.0 + 2.0, 5.0];
        let rows = [Row::dog(S2, R2)];
        let (up, de) = project(&m, &u, &rows);
        assert!((up[S2] - R2 * up[D]).abs() < 1e-12);
        // generalized momentum along the constraint's null space: J_2 R ω_2 + J_d ω_d
        let p = |v: &[f64; NB]| m[S2] * R2 * v[S2] + m[D] * v[D];
        assert!((p(&up) - p(&u)).abs() < 1e-9);
        assert!(de > 0.0);
        let mu = m[S2] * R2 * R2 * m[D] / (m[S2] * R2 * R2 + m[D]);
        assert!((de - 0.5 * mu * (2.0 / R2).powi(2)).abs() < 1e-9);
        assert_eq!((up[E], up[S1]), (u[E], u[S1]));
    }
}
