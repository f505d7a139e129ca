//! Geometry: quadtree patches over the input polygons, bounding spheres and cones, form-factor
//! estimates, and ray casting through a BVH for visibility.

pub mod cluster;
pub mod cone;
pub mod form_factor;
pub mod light_query;
pub mod patch;
pub mod solid_angle;
pub mod tracer;

pub use patch::{PatchGeom, PatchKey};
pub use tracer::{Hit, Tracer};
