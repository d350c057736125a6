//! DctPlant: the powertrain plant of plant-model.md, physics only.
//!
//! Component modules are pure functions of (parameters, state, inputs); [`system`]
//! composes them into one ODE with latched discrete modes and switching functions;
//! [`initial`] gives the initial state of plant-model §8. The FMI binding
//! (`crate::fmus::plant`) runs that ODE through the integration layer over each
//! communication step and maps it to the variable store; nothing here sees a value
//! reference or the FMI layer.

pub mod asperity;
pub mod clutch;
pub mod clutch_actuator_reduced;
pub mod constraints;
pub mod deps;
pub mod engine;
pub mod fluid;
pub mod fork;
pub mod gears;
pub mod hydraulic_laws;
pub mod hydraulics;
pub mod initial;
pub mod karnopp;
pub mod line_pressure;
pub mod params;
pub mod plant_support;
pub mod synchronizer;
pub mod system;
pub mod valve_delay;
pub mod vehicle;
