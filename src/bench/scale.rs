//! The scale benchmark's scene family: a closed room lit by one lamp, with a 6 x 6 grid of
//! tessellated columns and spheres on its floor (9 of them glossy), at any triangle count.
//! Only the tessellation changes with the size, so the scenes light alike and a solve's cost
//! against triangles measures the solver, not the scene.

use std::f32::consts::{PI, TAU};

use glam::Vec3;

use crate::rgb::Rgb;
use crate::scene::{Camera, Material, MaterialId, Polygon, Scene};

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
    Scene {
        polygons: b.polygons,
        materials: materials(),
        camera: Camera::look_at(
            p(0.5 * ROOM, 2.6, ROOM - 0.2),
            p(0.5 * ROOM, 0.6, 0.35 * ROOM),
            Vec3::Y,
            1.0,
        ),
        degenerate_dropped: 0,
        warnings: Vec::new(),
    }
}

/// Triangles of a scene, quads counted as two.
pub fn triangle_count(scene: &Scene) -> usize {
    scene.polygons.iter().map(|p| p.corner_count as usize - 2).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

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
