//! Generic FMI 2.0 Co-Simulation layer: the C ABI, the state machine, the variable store,
//! logging and FMU state. It knows "a model with value references and a do_step"
//! ([`model::Model`]) and nothing about gearboxes; `crate::fmus` registers the models.
//!
//! Layout (after the Reference FMUs' `fmi2Functions.c` / `cosimulation.c`):
//! - [`types`]: the FMI 2 C types, size-checked;
//! - [`state_machine`]: the `State` enum and the one table of allowed calls (SM-01);
//! - [`instance`]: the instance, its store and the one place that turns a failure into a
//!   status plus a log line (`Instance::dispatch`);
//! - [`logging`]: categories, enablement, message formatting;
//! - [`fmustate`]: FMU state capture and (de)serialization, CRC-32;
//! - [`uri`]: resource-location parsing;
//! - [`registry`]: live instance / state pointers;
//! - [`panic_guard`]: panic containment with a chaining, once-installed hook;
//! - [`ffi`]: the 34 exported functions, thin wrappers;
//! - [`model`], [`vars`]: the contract with the models.
//!
//! ABI-04: no `unwrap`, `expect`, `panic!`, `todo!`, `unimplemented!`, `unreachable!` or
//! unchecked indexing in this module (enforced below; tests opt out locally).
#![deny(
    clippy::unwrap_used,
    clippy::expect_used,
    clippy::panic,
    clippy::todo,
    clippy::unimplemented,
    clippy::unreachable,
    clippy::indexing_slicing
)]

pub mod ffi;
pub mod fmustate;
pub mod instance;
pub mod logging;
pub mod model;
pub mod panic_guard;
pub mod registry;
pub mod state_machine;
pub mod types;
pub mod uri;
pub mod vars;

#[cfg(test)]
#[allow(dead_code)] // shared with build.rs, which uses the rest
pub(crate) mod codegen;
#[cfg(test)]
pub(crate) mod test_support;
#[cfg(test)]
mod tests;
