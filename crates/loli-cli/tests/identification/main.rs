//! The rig-data pipeline and the identification loop, end to end, in one test binary: one
//! link instead of six, and the harness runs the slow loop tests side by side on the cores.

mod car_safe;
mod idloop;
mod loop_excitations;
mod loop_families;
mod real_data;
mod screen;
mod window;
