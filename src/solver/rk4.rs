//! Classic explicit fourth-order Runge-Kutta step (Kutta 1901):
//!
//! ```text
//! k1 = f(t, x)            k2 = f(t + h/2, x + h/2 k1)
//! k3 = f(t + h/2, x + h/2 k2)   k4 = f(t + h, x + h k3)
//! x1 = x + h/6 (k1 + 2 k2 + 2 k3 + k4)
//! ```

use super::rosenbrock::StepFail;
use super::{OdeSystem, Stats};

/// Work space of the RK4 method.
#[derive(Clone, Debug)]
pub(crate) struct Rk4Work {
    /// k2, k3, k4 (k1 is `f0`), `3 * n`.
    k: Vec<f64>,
    y: Vec<f64>,
}

impl Rk4Work {
    pub(crate) fn new(n: usize) -> Self {
        Rk4Work {
            k: vec![0.0; 3 * n],
            y: vec![0.0; n],
        }
    }

    pub(crate) fn dim(&self) -> usize {
        self.y.len()
    }

    /// One step of size `h` from `(t, x0)` with `f0 = f(t, x0)`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn step<S: OdeSystem + ?Sized>(
        &mut self,
        sys: &mut S,
        t: f64,
        h: f64,
        x0: &[f64],
        f0: &[f64],
        out: &mut [f64],
        stats: &mut Stats,
    ) -> Result<(), StepFail> {
        let n = self.y.len();
        let (k2, rest) = self.k.split_at_mut(n);
        let (k3, k4) = rest.split_at_mut(n);
        let hh = 0.5 * h;
        let th = t + hh;

        for i in 0..n {
            self.y[i] = x0[i] + hh * f0[i];
        }
        sys.rhs(th, &self.y, k2);
        for i in 0..n {
            self.y[i] = x0[i] + hh * k2[i];
        }
        sys.rhs(th, &self.y, k3);
        for i in 0..n {
            self.y[i] = x0[i] + h * k3[i];
        }
        sys.rhs(t + h, &self.y, k4);
        stats.rhs_evals += 3;
        let h6 = h / 6.0;
        for i in 0..n {
            out[i] = x0[i] + h6 * (f0[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
        if out.iter().any(|v| !v.is_finite()) {
            return Err(StepFail::NonFinite);
        }
        Ok(())
    }
}
