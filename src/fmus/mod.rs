//! The FMI bindings of the two models and their registry: the one place that binds the
//! generic FMI layer to the concrete models, and the only code that sees value references.
//!
//! - [`plant`] (with [`plant_params`]): DctPlant, the physics of `crate::plant`;
//! - [`controller`]: DctController, the controller of `crate::controller`.
//!
//! Each model has a table in `modelDescription/` (`<Model>.json` + `<Model>.vars`); `build.rs`
//! generates `OUT_DIR/<Model>_vars.rs` from it (index modules `r`, `i`, `b` into the
//! `VarStore` vectors, `vr` with the value references, `VARIABLES`, `GUID`,
//! `MODEL_DESCRIPTION_XML`, ...). Registering a model = one `pub mod <x>_vars`, one
//! `ModelInfo` static and one entry in [`MODELS`].

use crate::fmi2::model::ModelInfo;

pub mod controller;
pub mod plant;
pub mod plant_params;

/// Generated variable table of DctPlant (`crate::fmus::plant_vars::{r, i, b}`).
pub mod plant_vars {
    include!(concat!(env!("OUT_DIR"), "/DctPlant_vars.rs"));
}

/// DctPlant: the powertrain plant.
pub static PLANT: ModelInfo = ModelInfo {
    model_identifier: plant_vars::MODEL_IDENTIFIER,
    guid: plant_vars::GUID,
    variables: &plant_vars::VARIABLES,
    model_description_xml: plant_vars::MODEL_DESCRIPTION_XML,
    create: plant::create,
};

/// Generated variable table of DctController (`crate::fmus::controller_vars::{r, i, b}`).
pub mod controller_vars {
    include!(concat!(env!("OUT_DIR"), "/DctController_vars.rs"));
}

/// DctController: the integrated transmission controller. Its FMI binding lives in
/// [`controller`] so that `src/controller/` stays free of the FMI layer.
pub static CONTROLLER: ModelInfo = ModelInfo {
    model_identifier: controller_vars::MODEL_IDENTIFIER,
    guid: controller_vars::GUID,
    variables: &controller_vars::VARIABLES,
    model_description_xml: controller_vars::MODEL_DESCRIPTION_XML,
    create: controller::create,
};

/// Every model this library implements; `fmi2Instantiate` picks one by GUID.
pub static MODELS: &[&ModelInfo] = &[&PLANT, &CONTROLLER];

/// The model with this GUID.
pub fn find_by_guid(guid: &str) -> Option<&'static ModelInfo> {
    MODELS.iter().copied().find(|m| m.guid == guid)
}

/// The model with this modelIdentifier.
pub fn find_by_identifier(id: &str) -> Option<&'static ModelInfo> {
    MODELS.iter().copied().find(|m| m.model_identifier == id)
}
