//! Transmission-fluid properties — spec §4.6 "Fluid properties" (shared with §6).
//!
//! * Kinematic viscosity, Walther / ASTM D341:
//!   `log10(log10(ν + 0.7)) = A_W − B_W·log10(T)`, ν in mm²/s, T in K
//!   (A_W = 7.9319, B_W = 3.1044: ν = 33 mm²/s at 40 °C, 7.0 mm²/s at 100 °C).
//! * Density `ρ(T) = ρ15·[1 − α_ρ·(T − 288.15)]` [kg/m³] (ρ15 = 860, α_ρ = 6.5e-4 1/K).
//! * Dynamic viscosity `μ_f = ρ·ν` [Pa·s] (ν converted to m²/s); specific heat `c_p,oil` [J/(kg·K)].
//!
//! Assumptions: the correlation is evaluated with T clamped to `[t_min, t_max]`
//! (default −40 … 200 °C) so that finite inputs never overflow the double exponential;
//! pressure dependence of viscosity and density is neglected.

use super::plant_support::{require_finite, require_positive, ParamError};

/// Fluid-property parameters (spec §4.6, [E]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FluidParams {
    /// Walther constant A_W [-].
    pub a_walther: f64,
    /// Walther constant B_W [-].
    pub b_walther: f64,
    /// Walther offset added to ν in mm²/s (ASTM D341: 0.7) [mm²/s].
    pub walther_offset: f64,
    /// Density at 15 °C ρ15 [kg/m³].
    pub rho15: f64,
    /// Volumetric thermal-expansion coefficient α_ρ [1/K].
    pub alpha_rho: f64,
    /// Specific heat c_p,oil [J/(kg·K)].
    pub cp_oil: f64,
    /// Lower temperature bound of the correlation [K].
    pub t_min: f64,
    /// Upper temperature bound of the correlation [K].
    pub t_max: f64,
}

impl Default for FluidParams {
    fn default() -> Self {
        Self {
            a_walther: 7.9319,
            b_walther: 3.1044,
            walther_offset: 0.7,
            rho15: 860.0,
            alpha_rho: 6.5e-4,
            cp_oil: 2000.0,
            t_min: 233.15,
            t_max: 473.15,
        }
    }
}

impl FluidParams {
    /// Checks that every field is usable (positive density, ordered temperature range with
    /// positive density inside it, …).
    pub fn validate(&self) -> Result<(), ParamError> {
        require_finite("a_walther", self.a_walther)?;
        require_finite("b_walther", self.b_walther)?;
        require_finite("walther_offset", self.walther_offset)?;
        require_positive("rho15", self.rho15)?;
        require_finite("alpha_rho", self.alpha_rho)?;
        require_positive("cp_oil", self.cp_oil)?;
        require_positive("t_min", self.t_min)?;
        require_positive("t_max", self.t_max)?;
        if self.t_max < self.t_min {
            return Err(ParamError {
                parameter: "t_max",
                requirement: "must be >= t_min",
            });
        }
        if density(self, self.t_min) <= 0.0 || density(self, self.t_max) <= 0.0 {
            return Err(ParamError {
                parameter: "alpha_rho",
                requirement: "density must stay > 0 over [t_min, t_max]",
            });
        }
        Ok(())
    }

    fn clamp_temperature(&self, t: f64) -> f64 {
        super::plant_support::clamp(t, self.t_min, self.t_max)
    }
}

/// Fluid state at one temperature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FluidProperties {
    /// Density ρ [kg/m³].
    pub density: f64,
    /// Kinematic viscosity ν [m²/s].
    pub kinematic_viscosity: f64,
    /// Dynamic viscosity μ_f [Pa·s].
    pub dynamic_viscosity: f64,
    /// Specific heat c_p,oil [J/(kg·K)].
    pub specific_heat: f64,
}

/// Kinematic viscosity in **mm²/s** (the unit of the Walther law) at temperature `t` [K].
#[must_use]
pub fn kinematic_viscosity_mm2_per_s(p: &FluidParams, t: f64) -> f64 {
    let t = p.clamp_temperature(t);
    let loglog = p.a_walther - p.b_walther * t.log10();
    10f64.powf(10f64.powf(loglog)) - p.walther_offset
}

/// Kinematic viscosity ν [m²/s] at temperature `t` [K].
#[must_use]
pub fn kinematic_viscosity(p: &FluidParams, t: f64) -> f64 {
    kinematic_viscosity_mm2_per_s(p, t) * 1e-6
}

/// Density ρ(T) [kg/m³] at temperature `t` [K].
#[must_use]
pub fn density(p: &FluidParams, t: f64) -> f64 {
    let t = p.clamp_temperature(t);
    p.rho15 * (1.0 - p.alpha_rho * (t - 288.15))
}

/// Dynamic viscosity μ_f = ρ·ν [Pa·s] at temperature `t` [K].
#[must_use]
pub fn dynamic_viscosity(p: &FluidParams, t: f64) -> f64 {
    density(p, t) * kinematic_viscosity(p, t)
}

/// All properties at temperature `t` [K].
#[must_use]
pub fn properties(p: &FluidParams, t: f64) -> FluidProperties {
    let rho = density(p, t);
    let nu = kinematic_viscosity(p, t);
    FluidProperties {
        density: rho,
        kinematic_viscosity: nu,
        dynamic_viscosity: rho * nu,
        specific_heat: p.cp_oil,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::plant_support::test_util::rel;

    const C: f64 = 273.15;

    #[test]
    fn walther_fit_points() {
        let p = FluidParams::default();
        let nu40 = kinematic_viscosity_mm2_per_s(&p, 40.0 + C);
        let nu100 = kinematic_viscosity_mm2_per_s(&p, 100.0 + C);
        assert!(rel(nu40, 33.0) < 0.01, "nu40 = {nu40}");
        assert!(rel(nu100, 7.0) < 0.01, "nu100 = {nu100}");
    }

    #[test]
    fn dynamic_viscosity_spec_values() {
        let p = FluidParams::default();
        for (t_c, mu_mpas) in [(40.0, 27.9), (80.0, 8.7), (100.0, 5.7)] {
            let mu = dynamic_viscosity(&p, t_c + C) * 1e3;
            assert!(rel(mu, mu_mpas) < 0.01, "{t_c} °C: {mu} mPa·s vs {mu_mpas}");
        }
    }

    #[test]
    fn density_law_and_properties_consistency() {
        let p = FluidParams::default();
        assert!((density(&p, 288.15) - 860.0).abs() < 1e-12);
        let rho80 = density(&p, 80.0 + C);
        assert!((rho80 - 860.0 * (1.0 - 6.5e-4 * 65.0)).abs() < 1e-9);
        let props = properties(&p, 80.0 + C);
        assert_eq!(props.density, rho80);
        assert!((props.dynamic_viscosity - dynamic_viscosity(&p, 80.0 + C)).abs() < 1e-15);
        assert_eq!(props.specific_heat, 2000.0);
    }

    #[test]
    fn viscosity_decreases_with_temperature_and_stays_finite() {
        let p = FluidParams::default();
        let mut last = f64::INFINITY;
        for k in 0..=50 {
            let t = 200.0 + 10.0 * f64::from(k);
            let nu = kinematic_viscosity(&p, t);
            assert!(nu.is_finite() && nu > 0.0);
            assert!(nu <= last);
            last = nu;
        }
        assert!(kinematic_viscosity(&p, 1.0).is_finite());
        assert!(kinematic_viscosity(&p, 1e6).is_finite());
        assert!(p.validate().is_ok());
    }
}
