//! Shared fixtures of the ndfi-particles integration tests.

pub mod mmpld_bytes;
