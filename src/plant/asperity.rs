//! Greenwood–Williamson asperity-contact integrals — spec §4.6 "Asperity contact" and §8
//! "Tables" (Greenwood & Williamson 1966, Gaussian summit heights).
//!
//! `F_n(H) = 1/√(2π) · ∫_H^∞ (s − H)^n · e^(−s²/2) ds` for the dimensionless separation
//! `H = h/σ` [-] (h = mean plane separation [m], σ = combined RMS roughness [m]).
//! The clutch uses `F_{3/2}` (asperity load, `F_a = A_n·K_GW·F_{3/2}(H)`) and `F_1`
//! (real-contact-area ratio `A_r/A_n = π·η_s·β_s·σ·F_1(H)`).
//!
//! * Quadrature ([`gw_integral`]): substitution `s = H + u²` turns the integral into
//!   `2/√(2π) · ∫_0^U u^(2n+1) · e^(−(H+u²)²/2) du` (smooth, no end-point singularity for
//!   n = 3/2), integrated by 64-panel composite 8-point Gauss–Legendre on `[0, U]`,
//!   `U = sqrt(12 + max(−H, 0))` (the neglected tail is below e^(−72) relative). Accuracy
//!   ≤ 1e-12 relative on [−3, 4] (checked in the tests against the independent power series
//!   `F_n(H) = e^(−H²/2)/√(2π) · Σ_k (−H)^k/k! · 2^((n+k−1)/2) Γ((n+k+1)/2)`).
//! * Tables ([`AsperityTables`]): [`AsperityTables::shared`] for the FMU instances (the
//!   default node set in two static arrays of the library, so every instance of a process
//!   reads the nodes any instance has computed), shared between both clutches, each
//!   node computed once on first use, `DEFAULT_POINTS` = 1401 equidistant nodes on
//!   H ∈ [−3, 4] (ΔH = 0.005), linear interpolation (spec §4.6/§8). Interpolation error
//!   ≤ 4e-6 absolute and ≤ 2e-4 relative for H < 3.9 (tested; ≈ 5e-6 relative at H = 0).
//!
//! Assumptions / continuations (stated because the spec only defines [−3, 4]):
//! * **Above H = 4**: F = 0 (spec). To keep F continuous the node at H = 4 is set to 0
//!   (true values F_{3/2}(4) = 5.6e-6, F_1(4) = 7.1e-6, i.e. ≈ 0.1 N of pack force), so the
//!   last segment ramps linearly to 0 instead of jumping there. F is still kinked at H = 4.
//! * **Below H = −3**: the first table segment is extended linearly (continuous value and
//!   slope; monotone; F grows as the separation closes further). The pack's upper piston
//!   stop limits H ≥ −2 in the clutch model, so this branch is only reached by states beyond
//!   the stop. For finite results with any finite input H is floored at [`H_FLOOR`] = −1000.
//! * NaN arguments give 0 (no panic; index computation is saturating and bounded).

use std::sync::atomic::{AtomicU64, Ordering};

/// Lower end of the tabulated range (spec: H from −3 to 4).
pub const H_MIN: f64 = -3.0;
/// Upper end of the tabulated range; F = 0 above it.
pub const H_MAX: f64 = 4.0;
/// Default number of table nodes (ΔH = 0.005; spec §8 asks for ≥ 1400).
pub const DEFAULT_POINTS: usize = 1401;
/// Floor applied to H before the linear continuation below [`H_MIN`].
pub const H_FLOOR: f64 = -1.0e3;

/// Gauss–Legendre 8-point abscissae on [−1, 1] (positive half; symmetric).
const GL8_X: [f64; 4] = [
    0.183_434_642_495_649_8,
    0.525_532_409_916_329,
    0.796_666_477_413_626_7,
    0.960_289_856_497_536_3,
];
/// Gauss–Legendre 8-point weights matching [`GL8_X`].
const GL8_W: [f64; 4] = [
    0.362_683_783_378_362,
    0.313_706_645_877_887_3,
    0.222_381_034_453_374_5,
    0.101_228_536_290_376_3,
];
/// Panels of the composite Gauss–Legendre rule.
const PANELS: usize = 64;
/// 1/√(2π).
const INV_SQRT_2PI: f64 = 0.398_942_280_401_432_7;

/// Upper limit U of the u-integral for separation `big_h`.
fn upper_limit(big_h: f64) -> f64 {
    (12.0 + (-big_h).max(0.0)).sqrt()
}

/// Composite Gauss–Legendre of `2/√(2π)·∫_0^U g(u)·e^(−(H+u²)²/2) du` for several
/// integrand weights at once: `weights(u)` returns `[u^(2n_1+1), u^(2n_2+1)]`.
fn gw_quadrature<F: Fn(f64) -> [f64; 2]>(big_h: f64, weights: F) -> [f64; 2] {
    let u_max = upper_limit(big_h);
    let width = u_max / PANELS as f64;
    let half = 0.5 * width;
    let mut acc = [0.0; 2];
    for panel in 0..PANELS {
        let mid = (panel as f64 + 0.5) * width;
        for (x, w) in GL8_X.iter().zip(GL8_W.iter()) {
            for u in [mid - half * x, mid + half * x] {
                let s = big_h + u * u;
                let e = (-0.5 * s * s).exp() * w;
                let g = weights(u);
                acc[0] += g[0] * e;
                acc[1] += g[1] * e;
            }
        }
    }
    let scale = 2.0 * INV_SQRT_2PI * half;
    [acc[0] * scale, acc[1] * scale]
}

/// Accurate quadrature of the Greenwood–Williamson integral `F_n(H)` for `n ≥ 0` (any finite
/// H; see the module doc). Not table-based: use it for reference values and tests; the model
/// uses [`AsperityTables`]. Returns 0 for NaN arguments or negative `n`.
#[must_use]
pub fn gw_integral(n: f64, big_h: f64) -> f64 {
    if n.is_nan() || n < 0.0 || big_h.is_nan() {
        return 0.0;
    }
    let big_h = big_h.max(H_FLOOR);
    let p = 2.0 * n + 1.0;
    gw_quadrature(big_h, |u| [u.powf(p), 0.0])[0]
}

/// `F_{3/2}(H)` and `F_1(H)` by one quadrature pass (shared exponentials).
fn gw_pair(big_h: f64) -> (f64, f64) {
    let [f32, f1] = gw_quadrature(big_h, |u| {
        let u3 = u * u * u;
        [u3 * u, u3]
    });
    (f32, f1)
}

/// A node not computed yet (a NaN's bits: no node value is NaN).
const PENDING: u64 = u64::MAX;

/// The tables `F_{3/2}(H)` and `F_1(H)` on equidistant nodes over [`H_MIN`, `H_MAX`].
/// Build once with [`AsperityTables::new`] and pass by reference, or take the process's
/// [`AsperityTables::shared`] ones.
///
/// A node's pair of values is computed by quadrature the first time an interpolation
/// reads it (a pure function of the node index, so the same bits whenever and by whichever
/// thread it is computed; stored in atomics, so the tables stay `Sync`): an instance pays
/// only for the nodes its separations reach, instead of ≈ 0.7 M exponentials (≈ 55 M
/// instructions) at every instantiation, and with the shared tables only for the nodes no
/// instance of the process has reached before (a sweep instantiates the plant per case).
#[derive(Debug)]
pub struct AsperityTables {
    h_min: f64,
    step: f64,
    f_three_halves: Nodes,
    f_one: Nodes,
}

/// A table's node values: its own, or the library's static arrays of the default node set
/// (statics without heap memory: nothing to leak at a dlclose of the library).
#[derive(Debug)]
enum Nodes {
    Owned(Box<[AtomicU64]>),
    Shared(&'static [AtomicU64; DEFAULT_POINTS]),
}

impl std::ops::Deref for Nodes {
    type Target = [AtomicU64];
    fn deref(&self) -> &[AtomicU64] {
        match self {
            Nodes::Owned(v) => v,
            Nodes::Shared(v) => &v[..],
        }
    }
}

static SHARED_THREE_HALVES: [AtomicU64; DEFAULT_POINTS] =
    [const { AtomicU64::new(PENDING) }; DEFAULT_POINTS];
static SHARED_ONE: [AtomicU64; DEFAULT_POINTS] =
    [const { AtomicU64::new(PENDING) }; DEFAULT_POINTS];

/// The spacing of `n` equidistant nodes over [`H_MIN`, `H_MAX`].
fn node_step(n: usize) -> f64 {
    (H_MAX - H_MIN) / (n - 1) as f64
}

impl Default for AsperityTables {
    fn default() -> Self {
        Self::new()
    }
}

impl Clone for Nodes {
    fn clone(&self) -> Self {
        match self {
            Nodes::Owned(v) => Nodes::Owned(
                v.iter()
                    .map(|a| AtomicU64::new(a.load(Ordering::Relaxed)))
                    .collect(),
            ),
            Nodes::Shared(v) => Nodes::Shared(v),
        }
    }
}

impl Clone for AsperityTables {
    fn clone(&self) -> Self {
        Self {
            h_min: self.h_min,
            step: self.step,
            f_three_halves: self.f_three_halves.clone(),
            f_one: self.f_one.clone(),
        }
    }
}

impl PartialEq for AsperityTables {
    fn eq(&self, other: &Self) -> bool {
        self.h_min == other.h_min
            && self.step == other.step
            && self.f_three_halves_nodes() == other.f_three_halves_nodes()
            && self.f_one_nodes() == other.f_one_nodes()
    }
}

/// The two tables a node value is read from.
#[derive(Clone, Copy)]
enum Table {
    ThreeHalves,
    One,
}

impl AsperityTables {
    /// Tables with [`DEFAULT_POINTS`] nodes (computed on first use, see the type's doc).
    #[must_use]
    pub fn new() -> Self {
        Self::with_points(DEFAULT_POINTS)
    }

    /// Tables with `points` nodes (at least 2; smaller requests are raised to 2).
    #[must_use]
    pub fn with_points(points: usize) -> Self {
        let n = points.max(2);
        let step = node_step(n);
        let pending = || Nodes::Owned((0..n).map(|_| AtomicU64::new(PENDING)).collect());
        Self {
            h_min: H_MIN,
            step,
            f_three_halves: pending(),
            f_one: pending(),
        }
    }

    /// The default tables ([`AsperityTables::new`]'s nodes and values) on the library's
    /// static node arrays: what one instance has computed, the next one reads.
    #[must_use]
    pub fn shared() -> Self {
        Self {
            h_min: H_MIN,
            step: node_step(DEFAULT_POINTS),
            f_three_halves: Nodes::Shared(&SHARED_THREE_HALVES),
            f_one: Nodes::Shared(&SHARED_ONE),
        }
    }

    /// Node `i`'s value in `table`, computing the node's pair on first use.
    #[inline]
    fn value(&self, table: Table, i: usize) -> f64 {
        let slot = match table {
            Table::ThreeHalves => &self.f_three_halves[i],
            Table::One => &self.f_one[i],
        };
        let bits = slot.load(Ordering::Relaxed);
        if bits != PENDING {
            return f64::from_bits(bits);
        }
        let (a, b) = self.compute(i);
        self.f_three_halves[i].store(a.to_bits(), Ordering::Relaxed);
        self.f_one[i].store(b.to_bits(), Ordering::Relaxed);
        match table {
            Table::ThreeHalves => a,
            Table::One => b,
        }
    }

    /// The pair `(F_{3/2}, F_1)` of node `i`.
    #[cold]
    fn compute(&self, i: usize) -> (f64, f64) {
        if i + 1 == self.len() {
            // Continuity with F = 0 above H_MAX (see module doc).
            (0.0, 0.0)
        } else {
            gw_pair(H_MIN + self.step * i as f64)
        }
    }

    /// Computes every node not computed yet (for a bounded step cost afterwards: the
    /// fixed-step mode for HIL calls it at initialisation).
    pub fn fill_all(&self) {
        for i in 0..self.len() {
            let _ = self.value(Table::ThreeHalves, i);
        }
    }

    /// Number of nodes.
    #[must_use]
    pub fn len(&self) -> usize {
        self.f_three_halves.len()
    }

    /// `true` if the tables hold no node (never for tables built by this module).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.f_three_halves.is_empty()
    }

    /// Node spacing ΔH.
    #[must_use]
    pub fn step(&self) -> f64 {
        self.step
    }

    /// H of node `i`.
    #[must_use]
    pub fn node(&self, i: usize) -> f64 {
        self.h_min + self.step * i as f64
    }

    /// Tabulated `F_{3/2}` node values (all computed).
    #[must_use]
    pub fn f_three_halves_nodes(&self) -> Vec<f64> {
        (0..self.len())
            .map(|i| self.value(Table::ThreeHalves, i))
            .collect()
    }

    /// Tabulated `F_1` node values (all computed).
    #[must_use]
    pub fn f_one_nodes(&self) -> Vec<f64> {
        (0..self.len()).map(|i| self.value(Table::One, i)).collect()
    }

    /// Segment index and local coordinate for H (None above the table or for NaN;
    /// a negative coordinate in segment 0 below the table).
    fn locate(&self, big_h: f64, len: usize) -> Option<(usize, f64)> {
        let upper = self.h_min + self.step * (len.max(1) - 1) as f64;
        if len < 2 || big_h.is_nan() || big_h >= upper {
            return None;
        }
        let u = (big_h.max(H_FLOOR) - self.h_min) / self.step;
        if u <= 0.0 {
            return Some((0, u));
        }
        // `u` is finite and positive here; the cast saturates and is bounded below.
        let i = (u as usize).min(len - 2);
        Some((i, u - i as f64))
    }

    fn interpolate(&self, table: Table, big_h: f64) -> f64 {
        match self.locate(big_h, self.len()) {
            None => 0.0,
            Some((i, t)) => {
                let (a, b) = (self.value(table, i), self.value(table, i + 1));
                a + (b - a) * t
            }
        }
    }

    fn slope(&self, table: Table, big_h: f64) -> f64 {
        match self.locate(big_h, self.len()) {
            None => 0.0,
            Some((i, _)) => {
                let (a, b) = (self.value(table, i), self.value(table, i + 1));
                (b - a) / self.step
            }
        }
    }

    /// `F_{3/2}(H)` (linear interpolation; continuations as in the module doc).
    #[must_use]
    pub fn f_three_halves(&self, big_h: f64) -> f64 {
        self.interpolate(Table::ThreeHalves, big_h)
    }

    /// `dF_{3/2}/dH` of the interpolant (piecewise constant, ≤ 0; 0 above the table).
    /// Analytically `dF_{3/2}/dH = −(3/2)·F_{1/2}(H)`.
    #[must_use]
    pub fn f_three_halves_slope(&self, big_h: f64) -> f64 {
        self.slope(Table::ThreeHalves, big_h)
    }

    /// `F_1(H)` (linear interpolation; continuations as in the module doc).
    #[must_use]
    pub fn f_one(&self, big_h: f64) -> f64 {
        self.interpolate(Table::One, big_h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::plant_support::test_util::rel;

    #[test]
    fn shared_tables_are_the_default_tables_and_one_store() {
        let (a, b) = (AsperityTables::shared(), AsperityTables::shared());
        // a node one instance computes is the other's (the library's static arrays)
        let h = 0.123;
        let _ = a.f_three_halves(h);
        let i = ((h - H_MIN) / a.step()) as usize;
        assert_ne!(b.f_three_halves[i].load(Ordering::Relaxed), PENDING);
        assert_ne!(b.f_one[i + 1].load(Ordering::Relaxed), PENDING);
        // the same grid and, node for node, the same bits as a table of its own
        let own = AsperityTables::new();
        assert_eq!(
            (a.len(), a.step().to_bits()),
            (own.len(), own.step().to_bits())
        );
        assert!(a == own && b.clone() == own);
        for hh in [-3.5, -1.0, 0.0, 0.7, 3.99] {
            assert_eq!(a.f_one(hh).to_bits(), own.f_one(hh).to_bits());
        }
    }

    /// Γ(1/4) and Γ(3/4) (independent constants for the series check).
    const GAMMA_1_4: f64 = 3.625_609_908_221_908;
    const GAMMA_3_4: f64 = 1.225_416_702_465_177_6;

    /// Independent evaluation: entire power series of `e^(H²/2)·√(2π)·F_n(H)` in H,
    /// `Σ_k (−H)^k/k! · g_k`, `g_k = 2^((n+k−1)/2)·Γ((n+k+1)/2)`, `g_{k+2} = (n+k+1)·g_k`.
    /// Returns the value and its rounding-error bound (from `Σ|t_k|`, the series alternates
    /// for H > 0).
    fn series(n: f64, big_h: f64, g0: f64, g1: f64) -> (f64, f64) {
        // t_k = (−H)^k/k!·g_k, with even and odd chains advanced by two.
        let mut even = g0;
        let mut odd = -big_h * g1;
        let mut sum = even + odd;
        let mut abs_sum = even.abs() + odd.abs();
        let mut k = 0.0;
        for _ in 0..400 {
            even *= big_h * big_h * (n + k + 1.0) / ((k + 1.0) * (k + 2.0));
            odd *= big_h * big_h * (n + k + 2.0) / ((k + 2.0) * (k + 3.0));
            sum += even + odd;
            abs_sum += even.abs() + odd.abs();
            k += 2.0;
        }
        let scale = (-0.5 * big_h * big_h).exp() * INV_SQRT_2PI;
        (sum * scale, 20.0 * f64::EPSILON * abs_sum * scale)
    }

    fn series_f32_err(big_h: f64) -> (f64, f64) {
        // n = 3/2: g0 = 2^(1/4)·Γ(5/4), g1 = 2^(3/4)·Γ(7/4).
        let g0 = 2f64.powf(0.25) * GAMMA_1_4 / 4.0;
        let g1 = 2f64.powf(0.75) * 0.75 * GAMMA_3_4;
        series(1.5, big_h, g0, g1)
    }

    fn series_f1_err(big_h: f64) -> (f64, f64) {
        // n = 1: g0 = Γ(1) = 1, g1 = √2·Γ(3/2) = √(π/2).
        series(1.0, big_h, 1.0, (0.5 * std::f64::consts::PI).sqrt())
    }

    fn series_f32(big_h: f64) -> f64 {
        series_f32_err(big_h).0
    }

    fn series_f1(big_h: f64) -> f64 {
        series_f1_err(big_h).0
    }

    #[test]
    fn gauss_legendre_rule_is_exact_to_degree_15() {
        for degree in 0..=15 {
            let mut q = 0.0;
            for (x, w) in GL8_X.iter().zip(GL8_W.iter()) {
                q += w * (x.powi(degree) + (-x).powi(degree));
            }
            let exact = if degree % 2 == 0 {
                2.0 / f64::from(degree + 1)
            } else {
                0.0
            };
            assert!((q - exact).abs() < 1e-15, "degree {degree}: {q} vs {exact}");
        }
    }

    /// Second independent evaluation: composite Simpson (200 000 intervals) of the original
    /// integral after `s = H + t`, `t = v²` removed the t^(1/2) end-point singularity of n = 3/2:
    /// `∫_0^∞ t^n e^(−(H+t)²/2) dt = ∫_0^V 2v^(2n+1) e^(−(H+v²)²/2) dv` on a fixed V = 6.
    fn simpson(n: f64, big_h: f64) -> f64 {
        let intervals = 200_000;
        let v_max = 6.0;
        let dv = v_max / f64::from(intervals);
        let g = |v: f64| 2.0 * v.powf(2.0 * n + 1.0) * (-0.5 * (big_h + v * v).powi(2)).exp();
        let mut sum = g(0.0) + g(v_max);
        for i in 1..intervals {
            let w = if i % 2 == 1 { 4.0 } else { 2.0 };
            sum += w * g(f64::from(i) * dv);
        }
        sum * dv / 3.0 * INV_SQRT_2PI
    }

    #[test]
    fn spec_reference_values_f32() {
        // Spec §4.6: F_{3/2}(0) = 0.4300, (0.5) = 0.1952, (1) = 0.07567, (2) = 6.648e-3.
        let t = AsperityTables::new();
        // F_1 closed forms at nodes: F_1(0) = 1/√(2π), F_1(H) − F_1(−H) = −H.
        assert!((t.f_one(0.0) - INV_SQRT_2PI).abs() < 1e-13);
        assert!((t.f_one(-1.0) - t.f_one(1.0) - 1.0).abs() < 1e-12);
        for (h, spec, digits) in [
            (0.0, 0.4300, 5e-5),
            (0.5, 0.1952, 5e-5),
            (1.0, 0.075_67, 5e-6),
            (2.0, 6.648e-3, 5e-7),
        ] {
            let independent = series_f32(h);
            assert!(
                (independent - spec).abs() <= digits,
                "series {h}: {independent}"
            );
            let quad = simpson(1.5, h);
            assert!(rel(quad, independent) < 1e-10, "simpson {h}: {quad}");
            assert!(rel(simpson(1.0, h), series_f1(h)) < 1e-10);
            assert!((gw_integral(1.5, h) - spec).abs() <= digits);
            assert!((t.f_three_halves(h) - spec).abs() <= digits, "table {h}");
        }
    }

    #[test]
    fn quadrature_matches_independent_series() {
        let mut h = -3.0;
        while h <= 4.0 {
            let (a, b) = gw_pair(h);
            let (sa, ea) = series_f32_err(h);
            let (sb, eb) = series_f1_err(h);
            // Quadrature accurate to 1e-12 relative, up to the series' own rounding bound.
            assert!(
                (a - sa).abs() < 1e-12 * sa + ea,
                "F32({h}) = {a} vs {sa} ± {ea}"
            );
            assert!(
                (b - sb).abs() < 1e-12 * sb + eb,
                "F1({h}) = {b} vs {sb} ± {eb}"
            );
            assert!(
                ea < 1e-7 * sa && eb < 1e-7 * sb,
                "series too ill-conditioned at {h}"
            );
            assert!((gw_integral(1.5, h) - sa).abs() < 1e-12 * sa + ea);
            assert!((gw_integral(1.0, h) - sb).abs() < 1e-12 * sb + eb);
            h += 0.0625;
        }
        // F_1 identity F_1(H) − F_1(−H) = −H (exact for a symmetric density).
        for h in [0.3, 1.0, 2.5] {
            assert!((gw_integral(1.0, h) - gw_integral(1.0, -h) + h).abs() < 1e-13);
        }
        // F_0(H) = Q(H): F_0(0) = 1/2.
        assert!((gw_integral(0.0, 0.0) - 0.5).abs() < 1e-14);
    }

    #[test]
    fn table_interpolation_accuracy_and_size() {
        let t = AsperityTables::new();
        assert!(t.len() >= 1400);
        assert!((t.step() - 0.005).abs() < 1e-15);
        // Off-node points (between nodes), against the series.
        let mut h = -2.9987;
        while h < 3.9 {
            let a = t.f_three_halves(h);
            let b = t.f_one(h);
            let sa = series_f32(h);
            let sb = series_f1(h);
            assert!(
                (a - sa).abs() < 4e-6 && (a - sa).abs() < 2e-4 * sa,
                "F32({h})"
            );
            assert!(
                (b - sb).abs() < 4e-6 && (b - sb).abs() < 2e-4 * sb,
                "F1({h})"
            );
            h += 0.0371;
        }
    }

    #[test]
    fn lazily_computed_nodes_are_the_quadrature_bits_in_any_order() {
        // nodes read in a scattered order (an interpolation, a slope, another table first)
        // hold the bits of the eager build's quadrature at their H, and a clone or a second
        // instance sees the same
        let t = AsperityTables::new();
        let _ = (
            t.f_one(1.234),
            t.f_three_halves_slope(-2.5),
            t.f_three_halves(3.999),
        );
        let copy = t.clone();
        let nodes = t.f_three_halves_nodes();
        let ones = copy.f_one_nodes();
        for i in 0..t.len() {
            let (a, b) = if i + 1 == t.len() {
                (0.0, 0.0)
            } else {
                gw_pair(H_MIN + t.step() * i as f64)
            };
            assert_eq!(nodes[i].to_bits(), a.to_bits(), "F32 node {i}");
            assert_eq!(ones[i].to_bits(), b.to_bits(), "F1 node {i}");
        }
        assert!(t == AsperityTables::new());
    }

    #[test]
    fn table_continuations_and_monotonicity() {
        let t = AsperityTables::new();
        // Above 4: zero, continuous at 4.
        assert_eq!(t.f_three_halves(4.0), 0.0);
        assert_eq!(t.f_three_halves(4.5), 0.0);
        assert_eq!(t.f_one(100.0), 0.0);
        assert!(t.f_three_halves(3.999_999) < 1e-8);
        // Below −3: linear extension of the first segment, continuous.
        let f_at = t.f_three_halves(-3.0);
        let slope = t.f_three_halves_slope(-3.0);
        assert!((f_at - series_f32(-3.0)).abs() < 1e-12);
        assert!((t.f_three_halves(-3.5) - (f_at - 0.5 * slope)).abs() < 1e-12);
        assert!(slope < 0.0);
        // Slope of the interpolant ≈ −3/2·F_{1/2} (exact derivative).
        for h in [-2.0, 0.0, 0.75, 2.0] {
            let exact = -1.5 * gw_integral(0.5, h + 0.0025);
            assert!(rel(t.f_three_halves_slope(h + 0.001), exact) < 1e-4, "{h}");
        }
        // Monotone non-increasing over all nodes; finite for extreme arguments.
        let nodes = t.f_three_halves_nodes();
        assert!(nodes.windows(2).all(|w| w[1] <= w[0]));
        let ones = t.f_one_nodes();
        assert!(ones.windows(2).all(|w| w[1] <= w[0]));
        for h in [-1e300, -1e6, -1e3, f64::MIN, f64::MAX, 1e300] {
            assert!(t.f_three_halves(h).is_finite());
            assert!(t.f_one(h).is_finite());
        }
        assert_eq!(t.f_three_halves(f64::NAN), 0.0);
        assert_eq!(gw_integral(1.5, f64::NAN), 0.0);
        // Degenerate table sizes do not panic.
        let tiny = AsperityTables::with_points(0);
        assert_eq!(tiny.len(), 2);
        assert!(tiny.f_three_halves(0.0).is_finite());
        assert!(!tiny.is_empty());
    }
}
