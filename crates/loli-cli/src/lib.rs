//! The `loli` command's library: rig records, identification, the study and the loop, packing,
//! benchmarks and reports. The algorithms return typed outcomes; only [`report`] (and [`pack`],
//! through it) writes files, [`commands`] holds the subcommands' arguments, and only the binary's
//! `main` sees the command line.
#![deny(unsafe_code)]

pub mod bench;
pub mod commands;
pub mod coupling;
pub mod coverage;
pub mod eval;
pub mod idloop;
pub mod licenses;
pub mod misses;
pub mod pack;
pub mod pipeline;
pub mod quality;
pub mod record;
pub mod report;
pub mod rig;
pub mod study;
pub mod window;
