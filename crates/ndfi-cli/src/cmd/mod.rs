pub mod bake;
pub mod compare;
pub mod demo;
pub mod export_pov;
pub mod gen;
pub mod info;
pub mod ndf_dump;
pub mod render;
