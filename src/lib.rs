//! loli: LOLIMOT damper identification from rig data, packed as FMI 2.0 co-simulation FMUs.
//!
//! Pure, safe math modules ([`model`], [`lolimot`], [`signal`], [`rig`], [`features`],
//! [`newton`], [`quarter_car`]) know nothing of FMI. [`fmu`] holds the two FMU models as safe
//! Rust; [`fmi2`] holds every `unsafe` line and exports the C API of both from this one cdylib.
#![deny(unsafe_code)]

pub mod bench;
pub mod features;
#[allow(unsafe_code)]
pub mod fmi2;
pub mod fmu;
pub mod idloop;
pub mod io;
pub mod lolimot;
pub mod md;
pub mod model;
pub mod newton;
pub mod pack;
pub mod params;
pub mod pipeline;
pub mod plot;
pub mod quarter_car;
pub mod rig;
pub mod signal;
pub mod study;
