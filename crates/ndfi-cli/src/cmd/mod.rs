pub mod demo;
pub mod gen;
pub mod info;
pub mod render;
