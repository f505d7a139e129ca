//! The view: the eye as an object of the hierarchy, images and mesh pictures.

mod coverage;
mod element_samples;
mod eye;
mod final_gather;
mod glossy_point;
pub mod image;
mod lights;
mod mesh;
mod pixel;
mod shadows;
mod surface;
mod terms;
pub mod view;

pub use image::{relative_rmse, Image};
pub use terms::Term;
pub use view::{render_image, render_mesh, render_transport, View, ViewTransport};
