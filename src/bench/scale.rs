//! The scale benchmark's scene family: a closed room lit by one lamp, with a 6 x 6 grid of
//! tessellated columns and spheres on its floor (9 of them glossy), at any triangle count.
//! Only the tessellation changes with the size, so the scenes light alike and a solve's cost
//! against triangles measures the solver, not the scene.

use std::f32::consts::{PI, TAU};

use glam::Vec3;
use serde::Serialize;

use crate::pipeline::{render_scene, RenderError, RenderSettings};
use crate::rgb::Rgb;
use crate::scene::{Camera, Material, MaterialId, Polygon, Scene};
use crate::solver::Silent;

/// Room extent in x and z; its height is 4.
const ROOM: f32 = 10.0;
const HEIGHT: f32 = 4.0;
/// Objects per row of the grid.
const GRID: usize = 6;

const GREY: u32 = 0;
const RED: u32 = 1;
const GREEN: u32 = 2;
const LAMP: u32 = 3;
const PALE: u32 = 4;
const BLUE: u32 = 5;
const GLOSSY: u32 = 6;

fn materials() -> Vec<Material> {
    let mut glossy = Material::lambertian("glossy", Rgb::splat(0.25));
    glossy.specular = Rgb::splat(0.4);
    glossy.exponent = 60.0;
    vec![
        Material::lambertian("grey", Rgb::splat(0.7)),
        Material::lambertian("red", Rgb::new(0.7, 0.15, 0.12)),
        Material::lambertian("green", Rgb::new(0.15, 0.6, 0.15)),
        Material::lambertian("lamp", Rgb::BLACK),
        Material::lambertian("pale", Rgb::new(0.8, 0.75, 0.6)),
        Material::lambertian("blue", Rgb::new(0.2, 0.3, 0.7)),
        glossy,
    ]
}

/// Collects polygons, dropping degenerate ones.
struct Builder {
    polygons: Vec<Polygon>,
}

impl Builder {
    fn add(&mut self, corners: &[Vec3], material: u32, emission: Rgb, node: &str) {
        if let Some(p) = Polygon::new(corners, MaterialId(material), emission, node.to_string()) {
            self.polygons.push(p);
        }
    }

    /// A wall quad split into `n x n` tiles (so the room's walls are not single giant patches
    /// at large sizes either), corners counter-clockwise seen from the front.
    fn tiled(&mut self, [a, b, c, d]: [Vec3; 4], n: usize, material: u32, node: &str) {
        let at = |u: f32, v: f32| a.lerp(b, u).lerp(d.lerp(c, u), v);
        for i in 0..n {
            for j in 0..n {
                let (u0, u1) = (i as f32 / n as f32, (i + 1) as f32 / n as f32);
                let (v0, v1) = (j as f32 / n as f32, (j + 1) as f32 / n as f32);
                self.add(&[at(u0, v0), at(u1, v0), at(u1, v1), at(u0, v1)], material, Rgb::BLACK, node);
            }
        }
    }

    /// A capped column standing on the floor: `sides` quads around in `rings` rows, and a fan
    /// of triangles on top.
    fn column(&mut self, base: Vec3, radius: f32, height: f32, sides: usize, material: u32, node: &str) {
        let rings = (sides / 2).max(1);
        let ring = |k: usize, y: f32| {
            let t = TAU * k as f32 / sides as f32;
            base + Vec3::new(radius * t.cos(), y, -radius * t.sin())
        };
        for r in 0..rings {
            let (y0, y1) = (height * r as f32 / rings as f32, height * (r + 1) as f32 / rings as f32);
            for k in 0..sides {
                self.add(
                    &[ring(k, y0), ring(k + 1, y0), ring(k + 1, y1), ring(k, y1)],
                    material,
                    Rgb::BLACK,
                    node,
                );
            }
        }
        let top = base + Vec3::Y * height;
        for k in 0..sides {
            self.add(&[top, ring(k, height), ring(k + 1, height)], material, Rgb::BLACK, node);
        }
    }

    /// A sphere of `sides` longitudes and `sides / 2` latitudes (planar quads, triangles at the
    /// poles).
    fn sphere(&mut self, center: Vec3, radius: f32, sides: usize, material: u32, node: &str) {
        let rows = (sides / 2).max(2);
        let at = |lat: usize, lon: usize| {
            let theta = PI * lat as f32 / rows as f32;
            let phi = TAU * lon as f32 / sides as f32;
            center + radius * Vec3::new(theta.sin() * phi.cos(), theta.cos(), -theta.sin() * phi.sin())
        };
        for lat in 0..rows {
            for lon in 0..sides {
                let (a, b, c, d) = (at(lat, lon), at(lat + 1, lon), at(lat + 1, lon + 1), at(lat, lon + 1));
                if lat == 0 {
                    self.add(&[a, b, c], material, Rgb::BLACK, node);
                } else if lat + 1 == rows {
                    self.add(&[a, b, d], material, Rgb::BLACK, node);
                } else {
                    self.add(&[a, b, c, d], material, Rgb::BLACK, node);
                }
            }
        }
    }
}

/// Triangles of the scene at `sides` segments (a quad counts two): walls and lamp, then 18
/// columns (`sides / 2` rings of quads and a fan on top) and 18 spheres (quads between
/// triangle fans at the poles).
fn triangles_at(sides: usize) -> usize {
    let walls = 6 * 16 * 2 + 2;
    let column = 2 * sides * (sides / 2).max(1) + sides;
    let rows = (sides / 2).max(2);
    let sphere = 2 * sides + 2 * sides * (rows - 2);
    let half = GRID * GRID / 2;
    walls + half * (column + sphere)
}

/// Segments around each object for the triangle count nearest `triangles`.
fn sides_for(triangles: usize) -> usize {
    (4..=2048).min_by_key(|&s| triangles_at(s).abs_diff(triangles)).unwrap_or(4)
}

/// The scene of the family with about `triangles` triangles (quads counted as two).
pub fn scale_scene(triangles: usize) -> Scene {
    let sides = sides_for(triangles);
    let mut b = Builder { polygons: Vec::new() };
    let p = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
    let tiles = 4;
    // Floor, ceiling and walls, all facing into the room.
    b.tiled(
        [p(0.0, 0.0, ROOM), p(ROOM, 0.0, ROOM), p(ROOM, 0.0, 0.0), p(0.0, 0.0, 0.0)],
        tiles,
        GREY,
        "floor",
    );
    b.tiled(
        [p(0.0, HEIGHT, 0.0), p(ROOM, HEIGHT, 0.0), p(ROOM, HEIGHT, ROOM), p(0.0, HEIGHT, ROOM)],
        tiles,
        GREY,
        "ceiling",
    );
    b.tiled(
        [p(0.0, 0.0, 0.0), p(ROOM, 0.0, 0.0), p(ROOM, HEIGHT, 0.0), p(0.0, HEIGHT, 0.0)],
        tiles,
        GREY,
        "back",
    );
    b.tiled(
        [p(ROOM, 0.0, ROOM), p(0.0, 0.0, ROOM), p(0.0, HEIGHT, ROOM), p(ROOM, HEIGHT, ROOM)],
        tiles,
        GREY,
        "front",
    );
    b.tiled(
        [p(0.0, 0.0, ROOM), p(0.0, 0.0, 0.0), p(0.0, HEIGHT, 0.0), p(0.0, HEIGHT, ROOM)],
        tiles,
        RED,
        "left",
    );
    b.tiled(
        [p(ROOM, 0.0, 0.0), p(ROOM, 0.0, ROOM), p(ROOM, HEIGHT, ROOM), p(ROOM, HEIGHT, 0.0)],
        tiles,
        GREEN,
        "right",
    );
    let (l0, l1, ly) = (0.5 * ROOM - 1.0, 0.5 * ROOM + 1.0, HEIGHT - 0.01);
    b.add(&[p(l0, ly, l0), p(l1, ly, l0), p(l1, ly, l1), p(l0, ly, l1)], LAMP, Rgb::splat(12.0), "lamp");
    let step = ROOM / GRID as f32;
    for i in 0..GRID {
        for j in 0..GRID {
            let base = p(step * (i as f32 + 0.5), 0.0, step * (j as f32 + 0.5));
            let material = if (i + j) % 4 == 0 { GLOSSY } else { [PALE, BLUE, GREY][(i * GRID + j) % 3] };
            let node = format!("object-{i}-{j}");
            if (i + j) % 2 == 0 {
                let height = 1.2 + 0.3 * ((i * 7 + j * 3) % 5) as f32;
                b.column(base, 0.3, height, sides, material, &node);
            } else {
                b.sphere(base + Vec3::Y * 0.45, 0.45, sides, material, &node);
            }
        }
    }
    Scene::new(
        b.polygons,
        materials(),
        Camera::look_at(p(0.5 * ROOM, 2.6, ROOM - 0.2), p(0.5 * ROOM, 0.6, 0.35 * ROOM), Vec3::Y, 1.0),
    )
}

/// One size of the scale benchmark.
#[derive(Clone, Debug, Serialize)]
pub struct ScalePoint {
    /// Triangles of the scene (a quad counts two).
    pub triangles: usize,
    /// Input patches (quads and triangles).
    pub input_patches: usize,
    /// Clusters over them.
    pub clusters: usize,
    /// Links into Lambertian receivers (between patches, and with a cluster end).
    pub links: usize,
    /// Triples through glossy reflectors (toward the eye included).
    pub triples: usize,
    /// Elements (leaf patches).
    pub elements: usize,
    /// Seconds of refinement (the hierarchy and the eye).
    pub refine_s: f64,
    /// Seconds of gathering.
    pub gather_s: f64,
    /// Seconds of the image.
    pub image_s: f64,
    /// MB the hierarchy and the view hold.
    pub hierarchy_mb: f64,
    /// Peak MB of the process's heap during the render, when the heap is counted.
    pub heap_peak_mb: Option<f64>,
}

impl ScalePoint {
    /// Links and triples together.
    pub fn all_links(&self) -> usize {
        self.links + self.triples
    }

    /// Refinement, gathering and image.
    pub fn seconds(&self) -> f64 {
        self.refine_s + self.gather_s + self.image_s
    }
}

/// Render the family at each size in `triangles` with `settings`, reporting each point.
pub fn run(
    triangles: &[usize],
    settings: &RenderSettings,
    report: &dyn Fn(&ScalePoint),
) -> Result<Vec<ScalePoint>, RenderError> {
    let mut out = Vec::new();
    for &n in triangles {
        let scene = scale_scene(n);
        crate::memory::reset_peak();
        let r = render_scene(&scene, settings, &Silent)?;
        let s = &r.stats;
        let p = ScalePoint {
            triangles: triangle_count(&scene),
            input_patches: s.input_patches,
            clusters: s.clusters,
            links: s.links_by_kind.lambertian,
            triples: s.links_by_kind.glossy,
            elements: s.elements,
            refine_s: s.timings_s.refine,
            gather_s: s.timings_s.gather,
            image_s: s.timings_s.image,
            hierarchy_mb: s.peak_mb,
            heap_peak_mb: crate::memory::heap_peak().map(|b| b as f64 / 1e6),
        };
        report(&p);
        out.push(p);
    }
    Ok(out)
}

/// Least-squares slope of `log f` against `log triangles` over the last `last` points.
pub fn slope(points: &[ScalePoint], last: usize, f: impl Fn(&ScalePoint) -> f64) -> f64 {
    let pts: Vec<(f64, f64)> =
        points.iter().rev().take(last).map(|p| ((p.triangles as f64).ln(), f(p).max(1e-12).ln())).collect();
    let m = pts.len() as f64;
    let (mx, my) = pts.iter().fold((0.0, 0.0), |a, p| (a.0 + p.0 / m, a.1 + p.1 / m));
    let num: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let den: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// The CSV of the points.
pub fn csv(points: &[ScalePoint]) -> String {
    let mut s = String::from(
        "triangles,input_patches,clusters,links,triples,elements,refine_s,gather_s,image_s,hierarchy_mb,heap_peak_mb\n",
    );
    for p in points {
        let heap = p.heap_peak_mb.map_or(String::new(), |m| format!("{m:.1}"));
        s += &format!(
            "{},{},{},{},{},{},{:.3},{:.3},{:.3},{:.1},{heap}\n",
            p.triangles,
            p.input_patches,
            p.clusters,
            p.links,
            p.triples,
            p.elements,
            p.refine_s,
            p.gather_s,
            p.image_s,
            p.hierarchy_mb
        );
    }
    s
}

/// Triangles of a scene, quads counted as two.
pub fn triangle_count(scene: &Scene) -> usize {
    scene.polygons.iter().map(|p| p.corner_count as usize - 2).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(triangles: usize, seconds: f64) -> ScalePoint {
        ScalePoint {
            triangles,
            input_patches: 0,
            clusters: 0,
            links: 0,
            triples: 0,
            elements: 0,
            refine_s: seconds,
            gather_s: 0.0,
            image_s: 0.0,
            hierarchy_mb: 0.0,
            heap_peak_mb: None,
        }
    }

    #[test]
    fn the_slope_of_a_power_law_is_its_exponent() {
        let pts: Vec<ScalePoint> =
            [1e3, 4e3, 16e3, 64e3].iter().map(|&n: &f64| point(n as usize, 2.0 * n.powf(1.3))).collect();
        assert!((slope(&pts, 3, ScalePoint::seconds) - 1.3).abs() < 1e-6);
    }

    #[test]
    fn the_family_hits_its_triangle_counts_within_a_fifth() {
        for target in [1_000, 4_000, 16_000, 64_000] {
            let n = triangle_count(&scale_scene(target));
            assert_eq!(n, triangles_at(sides_for(target)), "the count formula is the scene's");
            assert!(
                (n as f32 - target as f32).abs() < 0.2 * target as f32,
                "{target} triangles asked, {n} made"
            );
        }
    }
}
