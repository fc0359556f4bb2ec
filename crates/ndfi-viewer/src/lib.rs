//! The ndfi desktop viewer: orbit, zoom, relight and inspect an
//! NDF imposter, compare it with direct 1-spp rendering of the particles,
//! and reproduce any view with the printed `ndfi shade` command line.
//!
//! Only this crate depends on the GUI stack; everything but [`app`] is plain
//! computation that the tests call directly.

pub mod app;
pub mod frame;
pub mod script;
pub mod state;
