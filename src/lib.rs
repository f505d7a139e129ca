//! trirad: glossy and diffuse global illumination by the hierarchical three-point transport of
//! Aupperle and Hanrahan, "A Hierarchical Illumination Algorithm for Surfaces with Glossy
//! Reflection" (SIGGRAPH 1993).
//!
//! Layers point one way: [`scene`] -> [`geometry`] / [`brdf`] -> [`solver`] -> [`render`].

pub mod brdf;
pub mod geometry;
pub mod memory;
pub mod reference;
pub mod render;
pub mod rgb;
pub mod sampling;
pub mod scene;

pub use rgb::Rgb;
pub mod bench;
pub mod pipeline;
pub mod service;
pub mod solver;
