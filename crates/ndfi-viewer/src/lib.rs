//! The ndfi desktop viewer: orbit, zoom, relight and inspect the live NDF
//! of the view (particle data) or a baked NDF imposter, compare it with
//! direct 1-spp rendering of the particles, and reproduce any view with the
//! printed `ndfi render --method ndf` or `ndfi shade` command line.
//!
//! Only this crate depends on the GUI stack; everything but [`app`] is plain
//! computation that the tests call directly.

#![forbid(unsafe_code)]

pub mod app;
pub mod frame;
pub mod script;

// The GUI-free live view moved to the library, where `ndfi serve` and the
// notebook widget share it.
pub use ndfi::live;
pub use ndfi::live::state;
