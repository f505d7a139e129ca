//! The element mesh drawn over an image, kept apart from shading: it reads the hierarchy's and
//! the eye refinement's trees, not the radiance.

use rayon::prelude::*;

use super::eye::View;
use super::image::Image;
use super::surface::surface_point;
use crate::geometry::patch::locate_child;
use crate::geometry::{PatchGeom, PatchKey, Tracer};
use crate::rgb::Rgb;
use crate::scene::Scene;
use crate::solver::Hierarchy;

/// The element mesh drawn over an image: leaf edges of the patch quadtrees (and of the eye
/// refinement on glossy reflectors) in white, so the meshing of highlights shows.
pub fn render_mesh(scene: &Scene, tracer: &Tracer, h: &Hierarchy, view: &View, base: &Image) -> Image {
    let (width, height) = (base.width, base.height);
    let aspect = width as f32 / height as f32;
    let cam = &view.camera;
    let pixel_angle = 2.0 * (0.5 * cam.yfov).tan() / height as f32;
    let rows: Vec<Vec<Rgb>> = (0..height)
        .into_par_iter()
        .map(|y| {
            (0..width)
                .map(|x| {
                    let base_px = base.get(x, y);
                    let dir = cam.ray_direction(
                        (x as f32 + 0.5) / width as f32,
                        (y as f32 + 0.5) / height as f32,
                        aspect,
                    );
                    let Some(sp) = surface_point(scene, tracer, cam.position, dir) else {
                        return base_px;
                    };
                    let t = (sp.point - cam.position).length();
                    let footprint = t * pixel_angle / dir.dot(-sp.normal).abs().max(0.2);
                    let tri = scene.polygons[sp.input as usize].is_triangle();
                    // Walk the deeper of the patch tree and the eye tree.
                    let mut p = h.roots[sp.input as usize];
                    let mut key = PatchKey::root(sp.input);
                    let mut uv = sp.uv;
                    let mut in_patch_tree = true;
                    loop {
                        let deeper_patch = in_patch_tree && !h.patches[p as usize].is_leaf();
                        let deeper_eye = view.eye_patches.contains_key(&key.child(locate_child(tri, uv).0))
                            && key.depth < crate::geometry::patch::MAX_DEPTH;
                        if !deeper_patch && !deeper_eye {
                            break;
                        }
                        let (c, local) = locate_child(tri, uv);
                        if deeper_patch {
                            p = h.patches[p as usize].children[c as usize];
                        } else {
                            in_patch_tree = false;
                        }
                        key = key.child(c);
                        uv = local;
                    }
                    let edge_len = PatchGeom::of_key(key, &scene.polygons[sp.input as usize]).area.sqrt();
                    let d = if tri {
                        uv.x.min(uv.y).min(1.0 - uv.x - uv.y)
                    } else {
                        uv.x.min(uv.y).min(1.0 - uv.x).min(1.0 - uv.y)
                    };
                    if d * edge_len < 0.6 * footprint {
                        Rgb::new(1.0, 1.0, 1.0)
                    } else {
                        base_px
                    }
                })
                .collect()
        })
        .collect();
    Image { width, height, pixels: rows.into_iter().flatten().collect() }
}
