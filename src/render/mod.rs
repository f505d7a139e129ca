//! The view: the eye as an object of the hierarchy, images and mesh pictures.

pub mod image;

pub use image::{relative_rmse, Image};
