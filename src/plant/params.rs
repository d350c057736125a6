//! The plant's parameter set (plant-model §3.5, §4.2, §5.4, §6.1, §4.6 fluid, §9.3
//! switches) as typed structs. The FMI binding fills it from the variable store
//! (`crate::fmus::plant_params`): fixed parameters only change before initialisation;
//! tunable ones are re-read at every communication step.

use super::clutch::{ClutchLevel, ClutchParams};
use super::clutch_actuator_reduced::ReducedActuatorParams;
use super::engine::{EngineParams, FuelMode};
use super::fluid::FluidParams;
use super::fork::{ForkParams, SynCmdMode, ValveRouting};
use super::gears::{Gear, GearTable};
use super::hydraulics::{HydraulicsParams, Routing};
use super::line_pressure::LinePressureParams;
use super::synchronizer::SyncParams;
use super::vehicle::VehicleParams;

/// Rotational parameters of the driveline in neutral (§4.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DrivelineParams {
    /// Engine-side inertia J_e (crank, DMF, clutch drum, pump rotor) [kg·m²].
    pub j_e: f64,
    /// Differential and reflected output shafts J_d [kg·m²].
    pub j_d: f64,
    /// Driven wheels J_w [kg·m²].
    pub j_w: f64,
    /// Half-shaft stiffness k_hs [N·m/rad] and damping c_hs [N·m·s/rad].
    pub k_hs: f64,
    pub c_hs: f64,
    /// Differential spin loss c_d0 tanh(w_d/1) + c_d1 w_d (zero in the verification profile).
    pub c_d0: f64,
    pub c_d1: f64,
}

/// Gearbox rotation (§4.1, §4.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GearboxParams {
    pub gears: GearTable,
    /// Input shaft inertias J_1, J_2 [kg·m²].
    pub j_s: [f64; 2],
    /// Mesh efficiency (1 in the verification profile).
    pub eta_mesh: f64,
    /// Input-shaft spin loss c_s0 tanh(w_s/1) + c_s1 w_s (0 in the verification profile).
    pub c_s0: f64,
    pub c_s1: f64,
    /// Baumgarte time constant of locks and holds [s].
    pub tau_b: f64,
}

/// Reduced clutch actuation and the static clutch-valve characteristic (§6.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClutchValveParams {
    pub actuator: ReducedActuatorParams,
    /// Solenoid force gain K_F [N/A], offset i_0 [A], spring preload F_s0 [N],
    /// feedback area A_fb [m²]: p_c = (K_F (i − i_0) − F_s0)/A_fb, limited to p_L.
    pub k_f: f64,
    pub i_0: f64,
    pub f_s0: f64,
    pub a_fb: f64,
    /// Pressures from the commands (1) or from the currents (0).
    pub pressure_commands: bool,
    /// N218 cooling: largest flow [m³/s] and lag [s].
    pub q_cool_max: f64,
    pub tau_cool: f64,
}

impl ClutchValveParams {
    /// N218's commanded cooling flow Q_max·clamp((i − 0.1)/0.8, 0, 1) [m³/s] (plant-model §6.1).
    pub fn cooling_flow_command(&self, i_n218: f64) -> f64 {
        self.q_cool_max * super::plant_support::clamp((i_n218 - 0.1) / 0.8, 0.0, 1.0)
    }
    /// Static characteristic of N215/N216 (plant-model §6.2 [D]: 12.5 bar/A above 0.15 A).
    pub fn pressure_for_current(&self, i: f64) -> f64 {
        ((self.k_f * (i - self.i_0) - self.f_s0) / self.a_fb).max(0.0)
    }
}

/// Sump thermal node (§4.6).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SumpParams {
    pub c_oil: f64,
    pub g_hx: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SolverChoice {
    /// L-stable implicit Rosenbrock with error control.
    Implicit,
    /// Fixed-step explicit RK4.
    ExplicitRk4,
}

/// Everything the plant equations need.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantParams {
    pub engine: EngineParams,
    pub vehicle: VehicleParams,
    pub driveline: DrivelineParams,
    pub gearbox: GearboxParams,
    pub clutches: [ClutchParams; 2],
    pub clutch_level: ClutchLevel,
    pub valves: ClutchValveParams,
    pub sync: SyncParams,
    pub fork: ForkParams,
    pub routing: ValveRouting,
    pub syn_cmd_mode: SynCmdMode,
    pub line: LinePressureParams,
    /// Physical hydraulics (`hyd_level = 1`) and gear actuation (`syn_level = 1`).
    pub hyd_full: bool,
    pub syn_full: bool,
    pub hyd: HydraulicsParams,
    /// The valve routing in the form of [`super::hydraulics::Routing`].
    pub hyd_routing: Routing,
    pub fluid: FluidParams,
    pub sump: SumpParams,
    /// `profile` = 1: verification (no spin losses).
    pub verification: bool,
    /// `vehicle_level` = 0: rigid tyre and half-shafts (§5.3).
    pub rigid_vehicle: bool,
    pub fuel_mode: FuelMode,
    pub spark_from_mbt: bool,
    pub spark_reserve_deg: f64,
    pub prescribe_speeds: bool,
    pub init_mode: i32,
    pub init_gear: Option<Gear>,
    pub init_preselect: Option<Gear>,
    pub init_speed: f64,
    pub init_t_oil: f64,
    pub init_w_idle: f64,
    pub solver: SolverChoice,
    pub rtol: f64,
    pub h_max: f64,
    pub h_fixed: f64,
}
