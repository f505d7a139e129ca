//! The view: the eye as an object of the hierarchy, images and mesh pictures.

pub mod image;
pub mod view;

pub use image::{relative_rmse, Image};
pub use view::{render_image, render_mesh, render_transport, Term, View, ViewTransport};
