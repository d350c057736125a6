//! Numerical integration layer: stiff Rosenbrock-W integrator with step-size
//! control, fixed-step modes, zero-crossing location with restart.
//!
//! # Methods
//!
//! * [`Method::Rosenbrock`] — **ROS34PW2** (J. Rang, L. Angermann, BIT 45
//!   (2005) 761-787): 4-stage linearly implicit Rosenbrock-**W** method of
//!   order 3 with an embedded method of order 2, L-stable (`R(inf) = 0`; the
//!   embedded method has `|R(inf)| = 0.48`), stiffly accurate, single diagonal
//!   coefficient `gamma = 0.4358665215084590`. As a W-method its order 3
//!   holds for *any* approximation W of the Jacobian, so W (finite-difference
//!   or analytic) is reused over several steps. The order conditions, stiff
//!   accuracy and `R(inf) = 0` are verified from the coefficients in
//!   `tableau.rs` tests; the convergence order is measured in `tests.rs`.
//!   Step-size control on the weighted RMS norm of the embedded error
//!   estimate (`err ~ h^3`).
//! * [`Method::RosenbrockFixed`] — the same method with a fixed step and no
//!   error control (bit-reproducible regression runs).
//! * [`Method::Rk4`] — classic explicit RK4, fixed step.
//!
//! # Linear algebra
//!
//! Each stage solves `(I/(h gamma) - W) U_i = rhs_i`; the matrix is factored
//! (dense LU with partial pivoting, on nalgebra storage, see `linalg.rs`) only
//! when W changed or `h` changed by more than a relative 1e-6 (a factorisation
//! for `h' ~ h` is the same W-method with a shifted W). W (analytic from
//! [`OdeSystem::jacobian`], else forward differences, column-wise — by column groups
//! where the system declares its sparsity ([`OdeSystem::sparsity`], `sparsity.rs`) —,
//! perturbation `sqrt(eps) * max(|x_j|, atol_j/rtol)`; `df/dt` by one forward difference
//! unless [`OdeSystem::is_autonomous`]) is re-evaluated: at the start of every
//! [`Integrator::advance`] call (restart) unless `Settings::keep_jacobian`, after
//! `max_jac_age` accepted steps, after a rejected step that used an old W, and
//! whenever the caller calls [`Integrator::invalidate_jacobian`]. To avoid re-factoring on
//! every small step-size change, a proposed growth by less than 20 % keeps `h`.
//!
//! # Step-size control
//!
//! `err = sqrt(mean((e_i / (atol_i + rtol * max(|x0_i|, |x1_i|)))^2))`, step
//! accepted if `err <= 1`, `h_new = h * clamp(safety * err^(-1/3), fac_min,
//! fac_max)` (no growth right after a rejection), limited by `h_max`; a
//! rejected step asking for `h < max(h_min, 16 eps |t|)` is an error
//! ([`SolverError::StepSizeTooSmall`], or [`SolverError::NonFinite`] /
//! [`SolverError::SingularMatrix`] if that was the cause of the rejections).
//! NaN/inf inside a trial step only rejects it (adaptive mode); at an accepted
//! point, in the Jacobian, in `g`, or in fixed-step mode it is an error.
//! The first step is estimated as in Hairer-Norsett-Wanner I, II.4 unless
//! `h_init` is given; afterwards the estimate persists across calls.
//!
//! # Landing on `t_end`
//!
//! The step before `t_end` is shortened so that the final `t == t_end`
//! exactly (a remainder within `1 + 1e-8` of `h` is taken as one step; a
//! remainder below `2 h` is split in two equal steps). A step cut short for
//! landing does not shrink the carried-over step-size estimate. Fixed-step
//! modes use the grid `t_start + k h` of each call plus a shorter last step.
//!
//! # Events
//!
//! `g(t, x)` from [`OdeSystem::events`] is checked after every accepted step.
//! A component "fires" when it reaches zero or the opposite sign of its
//! reference sign (the last non-zero sign seen in this `advance` call; a
//! component that is exactly 0 at the start of the call takes its reference
//! sign just after the start — on the interpolant at `t0 + min(10 event_tol,
//! h/2)`, else from the end of the step — so it does not re-fire). The earliest
//! crossing is bracketed on the cubic Hermite interpolant (x, f at both step
//! ends), then verified and refined by re-integrating one step from the step
//! start (the method's own order), bracketed from the right: the returned
//! time `t` is at most `event_tol` after the earliest crossing of the
//! numerical solution, and the returned state is the integrated state at `t`,
//! where all reported components already show the new sign (or zero). With
//! `Settings::locate_events = false` (meant for the fixed-step methods) an event is
//! reported at the end of the step in which the sign changed, with the state there.
//!
//! # Determinism and persistence
//!
//! No threads, no hashing, no randomness, no allocation after the work
//! buffers are sized (construction or a change of dimension). By default every
//! `advance` call restarts the method (drops W), so its result depends only on
//! `(t, x, t_end)`, the settings and [`IntegratorState`] (step-size estimate +
//! statistics), which can be saved and restored for FMU state handling. With
//! `Settings::keep_jacobian` the kept W is part of that state too
//! ([`Integrator::save_jacobian`], [`Integrator::restore_jacobian`]).

mod events;
mod linalg;
mod rk4;
mod rosenbrock;
mod sparsity;
mod tableau;
#[cfg(test)]
mod tests;

use std::fmt;

use events::{crossed_mask, hermite, rising_mask, sgn, RootFinder};
use rk4::Rk4Work;
use rosenbrock::{RosWork, StepFail};
pub use sparsity::Sparsity;

/// The ODE system `x' = f(t, x)` with optional event functions `g(t, x)`.
pub trait OdeSystem {
    /// Number of states.
    fn dim(&self) -> usize;
    /// Right-hand side `dxdt = f(t, x)`. Must be deterministic; NaN/inf
    /// values are detected by the integrator and reported as errors.
    fn rhs(&mut self, t: f64, x: &[f64], dxdt: &mut [f64]);
    /// The right-hand side at a finite-difference probe of the Jacobian (a point the
    /// integrator never visits again): the same values as [`OdeSystem::rhs`]; a system that
    /// caches its evaluations can skip storing these.
    fn rhs_probe(&mut self, t: f64, x: &[f64], dxdt: &mut [f64]) {
        self.rhs(t, x, dxdt);
    }
    /// Number of event (zero-crossing) functions, at most 64.
    fn num_events(&self) -> usize {
        0
    }
    /// Event functions `g(t, x)`.
    fn events(&mut self, _t: f64, _x: &[f64], _g: &mut [f64]) {}
    /// Optional analytic Jacobian `df/dx`, row-major `n*n`
    /// (`jac[i*n + j] = df_i/dx_j`). Return `false` to use finite differences.
    fn jacobian(&mut self, _t: f64, _x: &[f64], _jac: &mut [f64]) -> bool {
        false
    }
    /// Optional structural sparsity of `df/dx` for the finite-difference Jacobian: set
    /// entry `(i, j)` of the (empty) `pattern` for every `f_i` whose evaluation reads `x_j`,
    /// as a value or through a branch, and return `true`; `false` (the default) for a dense
    /// Jacobian. A superset is allowed; a read left out makes the Jacobian wrong. With a
    /// pattern, W is differenced by Curtis–Powell–Reid column groups (columns that share
    /// no row perturbed together: one RHS call per group instead of per column), and every
    /// entry comes out bit-identical to the column-by-column difference.
    fn sparsity(&mut self, _pattern: &mut Sparsity) -> bool {
        false
    }
    /// `true` if `f` does not depend explicitly on `t`; saves the one RHS
    /// call per Jacobian used for the finite-difference `df/dt`.
    fn is_autonomous(&self) -> bool {
        false
    }
    /// `true` if state `j` appears in no right-hand side (a pure integral such as an
    /// energy or a distance): its Jacobian column is exactly zero and is not
    /// differenced, which saves one RHS call per such state and Jacobian.
    fn is_quadrature(&self, _j: usize) -> bool {
        false
    }
}

/// Integration method.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Method {
    /// ROS34PW2 with error control and step-size selection.
    Rosenbrock,
    /// ROS34PW2 with fixed step `h` (no error control).
    RosenbrockFixed { h: f64 },
    /// Classic RK4 with fixed step `h`.
    Rk4 { h: f64 },
}

/// Integrator settings.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    pub method: Method,
    /// Relative tolerance (adaptive mode).
    pub rtol: f64,
    /// Absolute tolerances, one per state, or a single value for all
    /// (must be > 0; also used to scale finite-difference perturbations).
    pub atol: Vec<f64>,
    /// Maximum step (adaptive mode). A final step landing on `t_end` may be
    /// longer by at most a relative 1e-8 to absorb rounding of `t_end - t`.
    pub h_max: f64,
    /// Minimum step (adaptive mode); a rejected step asking for less is an error.
    pub h_min: f64,
    /// First step if no estimate exists yet; 0 = automatic.
    pub h_init: f64,
    /// Absolute time tolerance of event location (seconds).
    pub event_tol: f64,
    /// Step-size controller safety factor.
    pub safety: f64,
    /// Minimum step-size change factor.
    pub fac_min: f64,
    /// Maximum step-size change factor.
    pub fac_max: f64,
    /// Number of accepted steps a Jacobian may be reused (1 = every step).
    pub max_jac_age: u32,
    /// Maximum number of step attempts per `advance` call.
    pub max_steps: u64,
    /// Keep the Rosenbrock Jacobian across `advance` calls (a W-method tolerates an
    /// aged Jacobian; it is still refreshed after `max_jac_age` steps and on
    /// rejections). The caller then invalidates it where the right-hand side changes
    /// discontinuously ([`Integrator::invalidate_jacobian`]) and saves it with
    /// [`Integrator::save_jacobian`] for bit-identical restores. `false`: every call
    /// restarts from a fresh Jacobian.
    pub keep_jacobian: bool,
    /// Locate events to `event_tol` (the default). `false`: an event takes effect at the
    /// end of the step in which a switching function changed sign, with the state there —
    /// no root finding and no re-integration, so a step's cost does not depend on the
    /// events in it (for real-time use of the fixed-step methods; the event time is then
    /// late by less than one step).
    pub locate_events: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            method: Method::Rosenbrock,
            rtol: 1e-6,
            atol: vec![1e-9],
            h_max: f64::INFINITY,
            h_min: 1e-14,
            h_init: 0.0,
            event_tol: 1e-9,
            safety: 0.9,
            fac_min: 0.2,
            fac_max: 5.0,
            max_jac_age: 10,
            max_steps: 1_000_000,
            keep_jacobian: false,
            locate_events: true,
        }
    }
}

/// Counters.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Stats {
    pub accepted_steps: u64,
    pub rejected_steps: u64,
    pub events: u64,
    pub rhs_evals: u64,
    pub jac_evals: u64,
    pub lu_factorizations: u64,
    /// Calls of `OdeSystem::events`.
    pub event_fn_evals: u64,
    /// Steps re-integrated to locate events.
    pub event_steps: u64,
}

/// Everything that influences future results besides settings and `(t, x)`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct IntegratorState {
    /// Step-size estimate for the next step (0 = none yet).
    pub h_est: f64,
    pub stats: Stats,
}

impl IntegratorState {
    /// Number of `f64` written by [`IntegratorState::save`].
    pub const SAVED_LEN: usize = 10;
    const TAG: f64 = 7.0e6 + 1.0;

    /// Append the state to `out` (counters as exact integers < 2^53).
    pub fn save(&self, out: &mut Vec<f64>) {
        let s = &self.stats;
        out.extend_from_slice(&[
            Self::TAG,
            self.h_est,
            s.accepted_steps as f64,
            s.rejected_steps as f64,
            s.events as f64,
            s.rhs_evals as f64,
            s.jac_evals as f64,
            s.lu_factorizations as f64,
            s.event_fn_evals as f64,
            s.event_steps as f64,
        ]);
    }

    /// Read a state written by [`IntegratorState::save`] from the start of `data`.
    pub fn load(data: &[f64]) -> Result<Self, SolverError> {
        if data.len() < Self::SAVED_LEN || data[0] != Self::TAG {
            return Err(SolverError::InvalidState);
        }
        let c = |v: f64| -> Result<u64, SolverError> {
            if (0.0..=9.007_199_254_740_992e15).contains(&v) && v.fract() == 0.0 {
                Ok(v as u64)
            } else {
                Err(SolverError::InvalidState)
            }
        };
        let h_est = data[1];
        if !(h_est.is_finite() && h_est >= 0.0) {
            return Err(SolverError::InvalidState);
        }
        Ok(IntegratorState {
            h_est,
            stats: Stats {
                accepted_steps: c(data[2])?,
                rejected_steps: c(data[3])?,
                events: c(data[4])?,
                rhs_evals: c(data[5])?,
                jac_evals: c(data[6])?,
                lu_factorizations: c(data[7])?,
                event_fn_evals: c(data[8])?,
                event_steps: c(data[9])?,
            },
        })
    }
}

/// Crossing direction of an event function.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Direction {
    /// From negative to zero/positive.
    Rising,
    /// From positive to zero/negative.
    Falling,
}

/// Events that fired at the located time (bit i = event function i).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EventInfo {
    pub fired: u64,
    /// Subset of `fired` that crossed in the rising direction.
    pub rising: u64,
}

impl EventInfo {
    pub fn fired(&self, i: usize) -> bool {
        i < 64 && self.fired & (1u64 << i) != 0
    }
    pub fn direction(&self, i: usize) -> Option<Direction> {
        if !self.fired(i) {
            None
        } else if self.rising & (1u64 << i) != 0 {
            Some(Direction::Rising)
        } else {
            Some(Direction::Falling)
        }
    }
    /// Fired events in increasing index order.
    pub fn iter(&self) -> impl Iterator<Item = (usize, Direction)> + '_ {
        (0..64).filter_map(move |i| self.direction(i).map(|d| (i, d)))
    }
}

/// Result of a successful [`Integrator::advance`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Advance {
    /// `t == t_end` exactly.
    Reached,
    /// Stopped at an event; `t` is the located time (`<= t_end`).
    Event(EventInfo),
}

/// Integration failure. `t`/`x` passed to `advance` hold the last good state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SolverError {
    InvalidSettings(&'static str),
    DimensionMismatch {
        expected: usize,
        got: usize,
    },
    /// Non-finite `t`/`t_end`, or `t_end < t`.
    InvalidTime {
        t: f64,
        t_end: f64,
    },
    StepSizeTooSmall {
        t: f64,
        h: f64,
    },
    /// NaN/inf in the state, the RHS, the Jacobian or the event functions.
    NonFinite {
        t: f64,
    },
    SingularMatrix {
        t: f64,
    },
    TooManySteps {
        t: f64,
    },
    TooManyEvents {
        n: usize,
    },
    /// Saved state data is malformed.
    InvalidState,
}

impl fmt::Display for SolverError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SolverError::InvalidSettings(m) => write!(f, "invalid solver settings: {m}"),
            SolverError::DimensionMismatch { expected, got } => {
                write!(
                    f,
                    "state dimension mismatch: expected {expected}, got {got}"
                )
            }
            SolverError::InvalidTime { t, t_end } => {
                write!(f, "invalid integration interval: t = {t}, t_end = {t_end}")
            }
            SolverError::StepSizeTooSmall { t, h } => {
                write!(f, "step size too small at t = {t}: h = {h:e}")
            }
            SolverError::NonFinite { t } => write!(f, "non-finite value at t = {t}"),
            SolverError::SingularMatrix { t } => write!(f, "singular iteration matrix at t = {t}"),
            SolverError::TooManySteps { t } => write!(f, "too many steps, stopped at t = {t}"),
            SolverError::TooManyEvents { n } => {
                write!(f, "{n} event functions, at most 64 supported")
            }
            SolverError::InvalidState => write!(f, "malformed saved integrator state"),
        }
    }
}

impl std::error::Error for SolverError {}

/// Relative slack allowed on the final step that lands on `t_end`.
const LANDING_SLACK: f64 = 1e-8;
/// A proposed step growth below this factor keeps `h` (and the factorisation).
const KEEP_BAND: f64 = 1.2;

/// State vectors of the current step.
#[derive(Clone, Debug, Default)]
struct Vecs {
    x0: Vec<f64>,
    f0: Vec<f64>,
    x1: Vec<f64>,
    err: Vec<f64>,
    /// Trial state of event location.
    xt: Vec<f64>,
    /// State at the right end of the event bracket.
    xe: Vec<f64>,
    f1: Vec<f64>,
    atol: Vec<f64>,
    /// Typical magnitudes for finite-difference perturbations.
    typ: Vec<f64>,
    g0: Vec<f64>,
    g1: Vec<f64>,
    gl: Vec<f64>,
    gr: Vec<f64>,
    gm: Vec<f64>,
    sign: Vec<i8>,
}

/// The integrator. See the module documentation.
#[derive(Clone, Debug)]
pub struct Integrator {
    settings: Settings,
    state: IntegratorState,
    n: usize,
    ne: usize,
    v: Vecs,
    ros: RosWork,
    rk4: Rk4Work,
}

impl Integrator {
    /// Validate the settings and allocate all work space for `dim` states.
    pub fn new(settings: Settings, dim: usize) -> Result<Self, SolverError> {
        validate(&settings)?;
        let mut it = Integrator {
            settings,
            state: IntegratorState::default(),
            n: usize::MAX,
            ne: 0,
            v: Vecs::default(),
            ros: RosWork::new(0),
            rk4: Rk4Work::new(0),
        };
        it.resize(dim, 0)?;
        Ok(it)
    }

    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    pub fn stats(&self) -> &Stats {
        &self.state.stats
    }

    /// The persistent state (copy it to save).
    pub fn state(&self) -> &IntegratorState {
        &self.state
    }

    /// Restore a state obtained from [`Integrator::state`].
    pub fn set_state(&mut self, state: IntegratorState) {
        self.state = state;
    }

    /// Drops the kept Jacobian (with `keep_jacobian`: after a discontinuous change of
    /// the right-hand side, e.g. a mode switch or a state jump).
    pub fn invalidate_jacobian(&mut self) {
        self.ros.invalidate();
    }

    /// Appends the Jacobian cache (see `Settings::keep_jacobian`); its length is fixed
    /// by the dimension.
    pub fn save_jacobian(&self, out: &mut Vec<f64>) {
        self.ros.save(out);
    }

    /// Restores the Jacobian cache written by [`Integrator::save_jacobian`].
    pub fn restore_jacobian(&mut self, data: &[f64]) -> Result<(), SolverError> {
        self.ros.restore(data)
    }

    /// Append the persistent state to `out`.
    pub fn save(&self, out: &mut Vec<f64>) {
        self.state.save(out);
    }

    /// Restore the persistent state from data written by [`Integrator::save`].
    pub fn restore(&mut self, data: &[f64]) -> Result<(), SolverError> {
        self.state = IntegratorState::load(data)?;
        Ok(())
    }

    /// (Re)allocate work space; only does something if the sizes change.
    fn resize(&mut self, n: usize, ne: usize) -> Result<(), SolverError> {
        if n != self.n {
            let s = &self.settings;
            let atol: Vec<f64> = match s.atol.len() {
                1 => vec![s.atol[0]; n],
                l if l == n => s.atol.clone(),
                _ => return Err(SolverError::InvalidSettings("atol length must be 1 or dim")),
            };
            let typ = atol
                .iter()
                .map(|a| if s.rtol > 0.0 { a / s.rtol } else { *a })
                .collect();
            let v = &mut self.v;
            for b in [
                &mut v.x0, &mut v.f0, &mut v.x1, &mut v.err, &mut v.xt, &mut v.xe, &mut v.f1,
            ] {
                *b = vec![0.0; n];
            }
            v.atol = atol;
            v.typ = typ;
            self.n = n;
        }
        if self.ros.dim() != n && !matches!(self.settings.method, Method::Rk4 { .. }) {
            self.ros = RosWork::new(n);
        }
        if self.rk4.dim() != n && matches!(self.settings.method, Method::Rk4 { .. }) {
            self.rk4 = Rk4Work::new(n);
        }
        if ne != self.ne {
            let v = &mut self.v;
            for b in [&mut v.g0, &mut v.g1, &mut v.gl, &mut v.gr, &mut v.gm] {
                *b = vec![0.0; ne];
            }
            v.sign = vec![0; ne];
            self.ne = ne;
        }
        Ok(())
    }

    /// Integrate from `*t` to exactly `t_end`, or to the first event.
    ///
    /// On success `*t`/`x` hold the final (or event) time and state; on error
    /// they hold the last accepted state. Every call restarts the method (keeping W
    /// only with `Settings::keep_jacobian`).
    ///
    /// After [`Advance::Event`] the caller switches its discrete mode, may
    /// change `x`, and calls `advance` again. Event functions are compared
    /// with their sign at the start of each call, so a `g` that the caller's
    /// state jump leaves at its *old* sign (e.g. a ball's height left
    /// slightly negative while the velocity is flipped) fires again
    /// immediately; set such a `g` to exactly 0 (height = 0) instead.
    pub fn advance<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t: &mut f64,
        x: &mut [f64],
        t_end: f64,
    ) -> Result<Advance, SolverError> {
        let n = sys.dim();
        if x.len() != n {
            return Err(SolverError::DimensionMismatch {
                expected: n,
                got: x.len(),
            });
        }
        let ne = sys.num_events();
        if ne > 64 {
            return Err(SolverError::TooManyEvents { n: ne });
        }
        self.resize(n, ne)?;
        if !t.is_finite() || !t_end.is_finite() || t_end < *t {
            return Err(SolverError::InvalidTime { t: *t, t_end });
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(SolverError::NonFinite { t: *t });
        }
        if t_end == *t {
            return Ok(Advance::Reached);
        }
        self.v.x0.copy_from_slice(x);
        let mut tc = *t;
        let r = self.run(sys, &mut tc, t_end);
        *t = tc;
        x.copy_from_slice(&self.v.x0);
        r
    }

    fn run<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t: &mut f64,
        t_end: f64,
    ) -> Result<Advance, SolverError> {
        // restart: drop the Jacobian / factorisation (unless the caller keeps it)
        if !self.settings.keep_jacobian {
            self.ros.invalidate();
        }
        if self.ne > 0 {
            let v = &mut self.v;
            sys.events(*t, &v.x0, &mut v.g0);
            self.state.stats.event_fn_evals += 1;
            if v.g0.iter().any(|g| !g.is_finite()) {
                return Err(SolverError::NonFinite { t: *t });
            }
            for (s, g) in v.sign.iter_mut().zip(&v.g0) {
                *s = sgn(*g);
            }
        }
        self.eval_f0(sys, *t)?;
        match self.settings.method {
            Method::Rosenbrock => self.run_adaptive(sys, t, t_end),
            Method::RosenbrockFixed { h } | Method::Rk4 { h } => self.run_fixed(sys, t, t_end, h),
        }
    }

    fn eval_f0<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, t: f64) -> Result<(), SolverError> {
        sys.rhs(t, &self.v.x0, &mut self.v.f0);
        self.state.stats.rhs_evals += 1;
        if self.v.f0.iter().any(|v| !v.is_finite()) {
            return Err(SolverError::NonFinite { t });
        }
        Ok(())
    }

    /// Weighted RMS norm of `v.err`.
    fn err_norm(&self) -> f64 {
        self.norm_of(&self.v.x0, &self.v.x1, &self.v.err)
    }

    /// Initial step guess (Hairer, Norsett & Wanner, Solving ODEs I, II.4).
    fn initial_step<S: OdeSystem + ?Sized>(&mut self, sys: &mut S, t: f64, remaining: f64) -> f64 {
        let s = &self.settings;
        let v = &mut self.v;
        let n = self.n.max(1) as f64;
        let (mut d0, mut d1) = (0.0, 0.0);
        for i in 0..self.n {
            let sc = v.atol[i] + s.rtol * v.x0[i].abs();
            d0 += (v.x0[i] / sc).powi(2);
            d1 += (v.f0[i] / sc).powi(2);
        }
        let (d0, d1) = ((d0 / n).sqrt(), (d1 / n).sqrt());
        let h0 = if d0 < 1e-5 || d1 < 1e-5 {
            1e-6
        } else {
            0.01 * d0 / d1
        };
        let h0 = h0.min(s.h_max).min(remaining);
        for i in 0..self.n {
            v.x1[i] = v.x0[i] + h0 * v.f0[i];
        }
        sys.rhs(t + h0, &v.x1, &mut v.f1);
        self.state.stats.rhs_evals += 1;
        let mut d2 = 0.0;
        for i in 0..self.n {
            let sc = v.atol[i] + s.rtol * v.x0[i].abs();
            d2 += ((v.f1[i] - v.f0[i]) / sc).powi(2);
        }
        let d2 = (d2 / n).sqrt() / h0;
        if !d2.is_finite() {
            return h0;
        }
        let dm = d1.max(d2);
        let h1 = if dm <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / dm).cbrt()
        };
        (100.0 * h0).min(h1).min(s.h_max).max(s.h_min)
    }

    fn run_adaptive<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t: &mut f64,
        t_end: f64,
    ) -> Result<Advance, SolverError> {
        let s = self.settings.clone_params();
        let mut h = self.state.h_est;
        if !(h > 0.0 && h.is_finite()) {
            h = if s.h_init > 0.0 {
                s.h_init
            } else {
                self.initial_step(sys, *t, t_end - *t)
            };
        }
        let mut last_rejected = false;
        let mut attempts = 0u64;
        loop {
            if *t == t_end {
                return Ok(Advance::Reached);
            }
            attempts += 1;
            if attempts > s.max_steps {
                return Err(SolverError::TooManySteps { t: *t });
            }
            let remaining = t_end - *t;
            let h_cand = h.min(s.h_max);
            let (h_step, last) = if remaining <= h_cand * (1.0 + LANDING_SLACK) {
                (remaining, true)
            } else if remaining < 2.0 * h_cand {
                (0.5 * remaining, false)
            } else {
                (h_cand, false)
            };
            if !last && *t + h_step <= *t {
                return Err(SolverError::StepSizeTooSmall { t: *t, h: h_step });
            }
            let shortened = h_step < h_cand;
            if !self.ros.jac_valid || self.ros.jac_age >= s.max_jac_age {
                let v = &self.v;
                self.ros
                    .compute_jacobian(sys, *t, &v.x0, &v.f0, &v.typ, &mut self.state.stats)?;
            }
            let v = &mut self.v;
            let res = self.ros.step(
                sys,
                *t,
                h_step,
                &v.x0,
                &v.f0,
                &mut v.x1,
                &mut v.err,
                &mut self.state.stats,
            );
            let (err, fail) = match res {
                Ok(()) => {
                    let e = self.err_norm();
                    if e.is_finite() {
                        (e, None)
                    } else {
                        (f64::INFINITY, Some(StepFail::NonFinite))
                    }
                }
                Err(f) => (f64::INFINITY, Some(f)),
            };
            if fail.is_none() && err <= 1.0 {
                // accepted
                let t_new = if last { t_end } else { *t + h_step };
                let fac = if err > 0.0 {
                    s.safety / err.cbrt()
                } else {
                    s.fac_max
                };
                let fac_hi = if last_rejected { 1.0 } else { s.fac_max };
                let mut h_next = h_step * fac.clamp(s.fac_min, fac_hi);
                if shortened {
                    // a step cut short to land on t_end says nothing against h_cand
                    h_next = h_next.max((h_step * fac).min(h_cand));
                } else if h_next >= h_step && h_next <= KEEP_BAND * h_step {
                    h_next = h_step;
                }
                // never propose less than h_min: a rejection at h_min fails
                let h_floor = s.h_min.max(16.0 * f64::EPSILON * t_new.abs());
                h = h_next.max(h_floor).min(s.h_max);
                self.state.h_est = h;
                last_rejected = false;
                self.ros.jac_age = self.ros.jac_age.saturating_add(1);
                self.ros.jac_fresh = false;
                self.state.stats.accepted_steps += 1;
                if let Some(ev) = self.check_events(sys, *t, h_step, t_new)? {
                    *t = ev.1;
                    return Ok(Advance::Event(ev.0));
                }
                std::mem::swap(&mut self.v.x0, &mut self.v.x1);
                *t = t_new;
                if *t != t_end {
                    self.eval_f0(sys, *t)?;
                }
            } else {
                self.state.stats.rejected_steps += 1;
                let fac = if fail.is_none() {
                    (s.safety / err.cbrt()).clamp(s.fac_min, 1.0)
                } else {
                    s.fac_min
                };
                let h_new = h_step * fac;
                last_rejected = true;
                if !self.ros.jac_fresh {
                    self.ros.jac_valid = false;
                }
                let h_floor = s.h_min.max(16.0 * f64::EPSILON * t.abs());
                if h_new < h_floor {
                    return Err(match fail {
                        Some(StepFail::NonFinite) => SolverError::NonFinite { t: *t },
                        Some(StepFail::Singular) => SolverError::SingularMatrix { t: *t },
                        None => SolverError::StepSizeTooSmall { t: *t, h: h_new },
                    });
                }
                h = h_new;
            }
        }
    }

    fn run_fixed<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t: &mut f64,
        t_end: f64,
        h: f64,
    ) -> Result<Advance, SolverError> {
        let max_steps = self.settings.max_steps;
        let max_jac_age = self.settings.max_jac_age;
        let is_rk4 = matches!(self.settings.method, Method::Rk4 { .. });
        let t_start = *t;
        let mut k: u64 = 0;
        loop {
            if *t == t_end {
                return Ok(Advance::Reached);
            }
            if k >= max_steps {
                return Err(SolverError::TooManySteps { t: *t });
            }
            let remaining = t_end - *t;
            // grid t_start + k h (no drift over long runs); the last step lands on t_end
            let t_new = if remaining <= h * (1.0 + LANDING_SLACK) {
                t_end
            } else {
                t_start + (k + 1) as f64 * h
            };
            let h_step = t_new - *t;
            if h_step <= 0.0 {
                return Err(SolverError::StepSizeTooSmall { t: *t, h });
            }
            let res = if is_rk4 {
                let v = &mut self.v;
                self.rk4.step(
                    sys,
                    *t,
                    h_step,
                    &v.x0,
                    &v.f0,
                    &mut v.x1,
                    &mut self.state.stats,
                )
            } else {
                if !self.ros.jac_valid || self.ros.jac_age >= max_jac_age {
                    let v = &self.v;
                    self.ros.compute_jacobian(
                        sys,
                        *t,
                        &v.x0,
                        &v.f0,
                        &v.typ,
                        &mut self.state.stats,
                    )?;
                }
                let v = &mut self.v;
                self.ros.step(
                    sys,
                    *t,
                    h_step,
                    &v.x0,
                    &v.f0,
                    &mut v.x1,
                    &mut v.err,
                    &mut self.state.stats,
                )
            };
            match res {
                Ok(()) => {}
                Err(StepFail::NonFinite) => return Err(SolverError::NonFinite { t: *t }),
                Err(StepFail::Singular) => return Err(SolverError::SingularMatrix { t: *t }),
            }
            k += 1;
            self.ros.jac_age = self.ros.jac_age.saturating_add(1);
            self.ros.jac_fresh = false;
            self.state.stats.accepted_steps += 1;
            if let Some(ev) = self.check_events(sys, *t, h_step, t_new)? {
                *t = ev.1;
                return Ok(Advance::Event(ev.0));
            }
            std::mem::swap(&mut self.v.x0, &mut self.v.x1);
            *t = t_new;
            if *t != t_end {
                self.eval_f0(sys, *t)?;
            }
        }
    }

    /// Re-integrate one step of size `tau` from the current step start into `v.xt`.
    ///
    /// The Rosenbrock redo is checked like a trial step: where its error estimate exceeds the
    /// tolerance the interval is re-integrated in 2, 4, ... [`MAX_REDO_SPLIT`] equal
    /// sub-steps until each passes (the last split's result is kept if none does). An
    /// unchecked redo across a non-smooth point of the right-hand side (a stage on the other
    /// side of the cavitation floor of a nearly empty clutch chamber) once put −1.8e10 Pa
    /// into the chamber and 1.8 m into its valve's spool at a located event, and the next
    /// step failed at a step size of 1e-12 s. A split whose sub-step overflows fails its check
    /// like an inaccurate one; the redo is an error only where the finest split overflows with
    /// a fresh W.
    fn redo_step<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t0: f64,
        tau: f64,
    ) -> Result<(), SolverError> {
        match self.redo_checked(sys, t0, tau) {
            // with a W several steps old every split can overflow where the step itself passed
            // (a K2 chamber at its piston's stop, its valve regulating the standby pressure:
            // the W of three steps before, the located event's redo split 2 and 4 times
            // inaccurate, 8 and 16 times overflowing, and the plant failed the fmi2DoStep);
            // once more with the Jacobian at the step's start, with which that redo passes
            Err(SolverError::NonFinite { .. }) if !self.ros.jac_fresh => {
                let v = &self.v;
                self.ros
                    .compute_jacobian(sys, t0, &v.x0, &v.f0, &v.typ, &mut self.state.stats)?;
                self.redo_checked(sys, t0, tau)
            }
            r => r,
        }
    }

    /// [`Self::redo_step`] with the current W.
    fn redo_checked<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t0: f64,
        tau: f64,
    ) -> Result<(), SolverError> {
        let single = self.redo_single(sys, t0, tau);
        if matches!(self.settings.method, Method::Rk4 { .. }) {
            return single;
        }
        match single {
            Ok(()) if self.norm_of(&self.v.x0, &self.v.xt, &self.v.err) <= 1.0 => return Ok(()),
            // (a non-finite redo is split like an inaccurate one)
            Ok(()) | Err(SolverError::NonFinite { .. }) => {}
            Err(e) => return Err(e),
        }
        let mut x = vec![0.0; self.n];
        let mut f = vec![0.0; self.n];
        let mut split = 2;
        let mut finite = false;
        while split <= MAX_REDO_SPLIT {
            let hs = tau / f64::from(split);
            x.copy_from_slice(&self.v.x0);
            f.copy_from_slice(&self.v.f0);
            let mut ok = true;
            finite = true;
            for k in 0..split {
                let ts = t0 + f64::from(k) * hs;
                if k > 0 {
                    sys.rhs(ts, &x, &mut f);
                    self.state.stats.rhs_evals += 1;
                    if f.iter().any(|v| !v.is_finite()) {
                        finite = false;
                        break;
                    }
                }
                let res = self.ros.step(
                    sys,
                    ts,
                    hs,
                    &x,
                    &f,
                    &mut self.v.xt,
                    &mut self.v.err,
                    &mut self.state.stats,
                );
                match res {
                    Ok(()) => {}
                    // a sub-step that blew up (its W nearly singular at this step size, or a
                    // stage across a non-smooth point): the next, finer split
                    Err(StepFail::NonFinite) => {
                        finite = false;
                        break;
                    }
                    Err(StepFail::Singular) => return Err(SolverError::SingularMatrix { t: ts }),
                }
                ok &= self.norm_of(&x, &self.v.xt, &self.v.err) <= 1.0;
                x.copy_from_slice(&self.v.xt);
            }
            if ok && finite {
                break;
            }
            split *= 2;
        }
        if finite {
            Ok(())
        } else {
            Err(SolverError::NonFinite { t: t0 })
        }
    }

    /// The error norm of [`Self::err_norm`] for a step `x0 -> x1` with error estimate `err`.
    fn norm_of(&self, x0: &[f64], x1: &[f64], err: &[f64]) -> f64 {
        if self.n == 0 {
            return 0.0;
        }
        let rtol = self.settings.rtol;
        let atol = &self.v.atol;
        let mut s = 0.0;
        for i in 0..self.n {
            let w = atol[i] + rtol * x0[i].abs().max(x1[i].abs());
            let e = err[i] / w;
            s += e * e;
        }
        (s / self.n as f64).sqrt()
    }

    /// One unchecked step of size `tau` from the current step start into `v.xt`.
    fn redo_single<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t0: f64,
        tau: f64,
    ) -> Result<(), SolverError> {
        self.state.stats.event_steps += 1;
        let v = &mut self.v;
        let res = match self.settings.method {
            Method::Rk4 { .. } => {
                self.rk4
                    .step(sys, t0, tau, &v.x0, &v.f0, &mut v.xt, &mut self.state.stats)
            }
            _ => self.ros.step(
                sys,
                t0,
                tau,
                &v.x0,
                &v.f0,
                &mut v.xt,
                &mut v.err,
                &mut self.state.stats,
            ),
        };
        match res {
            Ok(()) => Ok(()),
            Err(StepFail::NonFinite) => Err(SolverError::NonFinite { t: t0 }),
            Err(StepFail::Singular) => Err(SolverError::SingularMatrix { t: t0 }),
        }
    }

    /// Evaluate `g` at `(tm, v.xt)` into `v.gm`.
    fn eval_g_xt<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        tm: f64,
    ) -> Result<(), SolverError> {
        let v = &mut self.v;
        sys.events(tm, &v.xt, &mut v.gm);
        self.state.stats.event_fn_evals += 1;
        if v.gm.iter().any(|g| !g.is_finite()) {
            return Err(SolverError::NonFinite { t: tm });
        }
        Ok(())
    }

    /// After an accepted step `(t0, x0) -> (t1, x1)`: check the event
    /// functions; if any fired, locate the earliest crossing, put the state
    /// there into `v.x0` and return the event info and time.
    fn check_events<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t0: f64,
        h: f64,
        t1: f64,
    ) -> Result<Option<(EventInfo, f64)>, SolverError> {
        if self.ne == 0 {
            return Ok(None);
        }
        let tol = self.settings.event_tol;
        let mut have_f1 = false;
        {
            let v = &mut self.v;
            sys.events(t1, &v.x1, &mut v.g1);
            self.state.stats.event_fn_evals += 1;
            if v.g1.iter().any(|g| !g.is_finite()) {
                return Err(SolverError::NonFinite { t: t1 });
            }
            let undetermined = v.sign.iter().zip(&v.g1).any(|(s, g)| *s == 0 && *g != 0.0);
            if undetermined {
                // A component that was exactly 0 at the start of this advance
                // call: its reference sign is the sign just after the start,
                // taken on the interpolant at t0 + delta (delta = 10 event_tol,
                // at most h/2), else the sign at the step end.
                sys.rhs(t1, &v.x1, &mut v.f1);
                self.state.stats.rhs_evals += 1;
                have_f1 = true;
                let delta = (10.0 * tol).min(0.5 * h);
                let ok = v.f1.iter().all(|f| f.is_finite());
                if ok {
                    hermite(delta / h, h, &v.x0, &v.f0, &v.x1, &v.f1, &mut v.xt);
                    sys.events(t0 + delta, &v.xt, &mut v.gm);
                    self.state.stats.event_fn_evals += 1;
                }
                for i in 0..self.ne {
                    if v.sign[i] == 0 && v.g1[i] != 0.0 {
                        let gd = if ok && v.gm[i].is_finite() {
                            v.gm[i]
                        } else {
                            0.0
                        };
                        if gd != 0.0 {
                            v.sign[i] = sgn(gd);
                            v.g0[i] = gd;
                        } else {
                            v.sign[i] = sgn(v.g1[i]);
                            v.g0[i] = v.g1[i];
                        }
                    }
                }
            }
            if crossed_mask(&v.sign, &v.g1) == 0 {
                std::mem::swap(&mut v.g0, &mut v.g1);
                return Ok(None);
            }
            if !self.settings.locate_events {
                // at the step's end (Settings::locate_events)
                let fired = crossed_mask(&v.sign, &v.g1);
                let rising = rising_mask(&v.sign, fired);
                std::mem::swap(&mut v.x0, &mut v.x1);
                self.state.stats.events += 1;
                return Ok(Some((EventInfo { fired, rising }, t1)));
            }
        }

        // Phase 1: bracket on the cubic Hermite interpolant.
        let (tl, tr) = {
            let v = &mut self.v;
            if !have_f1 {
                sys.rhs(t1, &v.x1, &mut v.f1);
                self.state.stats.rhs_evals += 1;
            }
            v.gl.copy_from_slice(&v.g0);
            v.gr.copy_from_slice(&v.g1);
            let mut rf = RootFinder::new(t0, t1, tol);
            if v.f1.iter().all(|f| f.is_finite()) {
                while let Some(tm) = rf.next(&v.sign, &v.gl, &v.gr) {
                    let theta = (tm - t0) / h;
                    hermite(theta, h, &v.x0, &v.f0, &v.x1, &v.f1, &mut v.xt);
                    sys.events(tm, &v.xt, &mut v.gm);
                    self.state.stats.event_fn_evals += 1;
                    if v.gm.iter().any(|g| !g.is_finite()) {
                        // interpolant unusable: fall back to the full bracket
                        rf = RootFinder::new(t0, t1, tol);
                        v.gl.copy_from_slice(&v.g0);
                        v.gr.copy_from_slice(&v.g1);
                        break;
                    }
                    if crossed_mask(&v.sign, &v.gm) != 0 {
                        std::mem::swap(&mut v.gr, &mut v.gm);
                        rf.set_right(tm);
                    } else {
                        std::mem::swap(&mut v.gl, &mut v.gm);
                        rf.set_left(tm);
                    }
                }
            }
            (rf.tl, rf.tr)
        };

        // Phase 2: verify with the integrated solution; refine if needed.
        // Establish an actual bracket [a, b]: nothing crossed at a, something at b
        // (g at a in gl, at b in gr, state at b in xe).
        let a: f64;
        let b: f64;
        if tr == t1 {
            self.v.xe.copy_from_slice(&self.v.x1);
            self.v.gr.copy_from_slice(&self.v.g1);
        } else {
            self.redo_step(sys, t0, tr - t0)?;
            self.eval_g_xt(sys, tr)?;
            let v = &mut self.v;
            std::mem::swap(&mut v.xe, &mut v.xt);
            std::mem::swap(&mut v.gr, &mut v.gm);
        }
        if crossed_mask(&self.v.sign, &self.v.gr) != 0 {
            if tl > t0 {
                self.redo_step(sys, t0, tl - t0)?;
                self.eval_g_xt(sys, tl)?;
                let v = &mut self.v;
                if crossed_mask(&v.sign, &v.gm) != 0 {
                    // crossing earlier than the interpolant said: [t0, tl]
                    std::mem::swap(&mut v.xe, &mut v.xt);
                    std::mem::swap(&mut v.gr, &mut v.gm);
                    v.gl.copy_from_slice(&v.g0);
                    a = t0;
                    b = tl;
                } else {
                    std::mem::swap(&mut v.gl, &mut v.gm);
                    a = tl;
                    b = tr;
                }
            } else {
                self.v.gl.copy_from_slice(&self.v.g0);
                a = t0;
                b = tr;
            }
        } else {
            // crossing later than the interpolant said: [tr, t1]
            let v = &mut self.v;
            std::mem::swap(&mut v.gl, &mut v.gr);
            v.gr.copy_from_slice(&v.g1);
            v.xe.copy_from_slice(&v.x1);
            a = tr;
            b = t1;
        }
        let mut rf = RootFinder::new(a, b, tol);
        while let Some(tm) = {
            let v = &self.v;
            rf.next(&v.sign, &v.gl, &v.gr)
        } {
            self.redo_step(sys, t0, tm - t0)?;
            self.eval_g_xt(sys, tm)?;
            let v = &mut self.v;
            if crossed_mask(&v.sign, &v.gm) != 0 {
                std::mem::swap(&mut v.gr, &mut v.gm);
                std::mem::swap(&mut v.xe, &mut v.xt);
                rf.set_right(tm);
            } else {
                std::mem::swap(&mut v.gl, &mut v.gm);
                rf.set_left(tm);
            }
        }
        let v = &mut self.v;
        let fired = crossed_mask(&v.sign, &v.gr);
        let rising = rising_mask(&v.sign, fired);
        std::mem::swap(&mut v.x0, &mut v.xe);
        self.state.stats.events += 1;
        Ok(Some((EventInfo { fired, rising }, rf.tr)))
    }
}

/// Most sub-steps a checked event-location redo splits its interval into ([`Integrator::redo_step`]).
const MAX_REDO_SPLIT: u32 = 16;

/// Copy of the scalar settings used in the stepping loop.
#[derive(Clone, Copy)]
struct Params {
    h_max: f64,
    h_min: f64,
    h_init: f64,
    safety: f64,
    fac_min: f64,
    fac_max: f64,
    max_jac_age: u32,
    max_steps: u64,
}

impl Settings {
    fn clone_params(&self) -> Params {
        Params {
            h_max: self.h_max,
            h_min: self.h_min,
            h_init: self.h_init,
            safety: self.safety,
            fac_min: self.fac_min,
            fac_max: self.fac_max,
            max_jac_age: self.max_jac_age,
            max_steps: self.max_steps,
        }
    }
}

fn validate(s: &Settings) -> Result<(), SolverError> {
    let bad = SolverError::InvalidSettings;
    match s.method {
        Method::Rosenbrock => {}
        Method::RosenbrockFixed { h } | Method::Rk4 { h } => {
            if !(h > 0.0 && h.is_finite()) {
                return Err(bad("fixed step h must be positive and finite"));
            }
        }
    }
    if !(s.rtol >= 0.0 && s.rtol.is_finite()) {
        return Err(bad("rtol must be finite and >= 0"));
    }
    if s.atol.is_empty() || s.atol.iter().any(|a| !(*a > 0.0 && a.is_finite())) {
        return Err(bad("atol must be non-empty, finite and > 0"));
    }
    if s.h_max.is_nan() || s.h_max <= 0.0 {
        return Err(bad("h_max must be > 0"));
    }
    if !(s.h_min >= 0.0 && s.h_min < s.h_max) {
        return Err(bad("h_min must be >= 0 and < h_max"));
    }
    if !(s.h_init >= 0.0 && s.h_init.is_finite()) {
        return Err(bad("h_init must be finite and >= 0"));
    }
    if !(s.event_tol > 0.0 && s.event_tol.is_finite()) {
        return Err(bad("event_tol must be finite and > 0"));
    }
    if !(s.safety > 0.0 && s.safety <= 1.0) {
        return Err(bad("safety must be in (0, 1]"));
    }
    if !(s.fac_min > 0.0 && s.fac_min < 1.0) {
        return Err(bad("fac_min must be in (0, 1)"));
    }
    if !(s.fac_max > 1.0 && s.fac_max.is_finite()) {
        return Err(bad("fac_max must be finite and > 1"));
    }
    if s.max_jac_age == 0 {
        return Err(bad("max_jac_age must be >= 1"));
    }
    if s.max_steps == 0 {
        return Err(bad("max_steps must be >= 1"));
    }
    Ok(())
}
