//! Wet dual-clutch transmission powertrain as FMI 2.0 co-simulation FMUs.
//!
//! Layers (dependencies point down only):
//! - [`fmi2`]: the generic FMI 2.0 co-simulation C ABI (knows "a model with value
//!   references and a do_step", nothing about gearboxes);
//! - [`solver`]: integrators and event location, generic over a state vector;
//! - [`plant`]: the powertrain physics (no FMI);
//! - [`controller`]: the integrated transmission controller (pure, no FMI);
//! - [`estimation`]: wet-clutch friction estimation (filters, least squares, Stribeck fit);
//! - [`fmus`]: the two FMI bindings (variable store <-> plant, <-> controller) and the
//!   registry of models: the one place that binds the FMI layer to the models.

pub mod controller;
pub mod estimation;
pub mod fmi2;
pub mod fmus;
pub mod plant;
pub mod solver;
