//! loli: LOLIMOT damper identification from rig data, packed as FMI 2.0 co-simulation FMUs.
//!
//! Pure, safe math modules ([`model`], [`lolimot`], [`signal`], [`rig`], [`features`],
//! [`newton`], [`quarter_car`], [`idloop`]) know nothing of FMI; [`fmi2`] holds every `unsafe`
//! line and exports the C API of both FMUs from this one cdylib.
#![deny(unsafe_op_in_unsafe_fn)]

pub mod features;
pub mod io;
pub mod lolimot;
pub mod model;
pub mod params;
pub mod rig;
pub mod signal;
