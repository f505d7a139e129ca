//! The view: the eye as an object of the hierarchy, images and mesh pictures.

mod coverage;
mod eye;
mod final_gather;
mod glossy_point;
pub mod image;
mod lights;
mod mesh;
pub mod view;

pub use image::{relative_rmse, Image};
pub use view::{render_image, render_mesh, render_transport, Term, View, ViewTransport};
