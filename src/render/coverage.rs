//! Exact coverage of pixels by directly seen emitters.
//!
//! A lamp is often a hundred times brighter than the room around it, so a pixel on its edge is
//! mostly the fraction of the pixel the lamp covers: a hundred jittered samples leave that
//! fraction uncertain by about a percent, which is a whole unit of display range. An emitter's
//! polygon is planar and the camera a pinhole, so its image is a convex polygon: clipped to the
//! pixel's square, its area is the coverage exactly, independent of the seed and of the scene's
//! scale. What may hide part of it (a box edge in front of the lamp) is still estimated from
//! eye rays, as the rest of the pixel is.

use glam::{DVec2, Vec3};

use crate::sampling::Rng;
use crate::scene::{Camera, Scene};

/// Side of the square tiles (pixels) that bucket the footprints for lookup.
const TILE: u32 = 16;

/// The image of one uniformly emitting polygon, in pixel coordinates (x right, y down, pixel
/// `(x, y)` the unit square at `(x, y)`), convex and counter-clockwise in those coordinates.
#[derive(Clone, Debug)]
pub(super) struct Footprint {
    /// The input polygon.
    polygon: u32,
    corners: Vec<DVec2>,
    /// Bounding box: `[x0, y0, x1, y1]`.
    bounds: [f64; 4],
}

/// The emitters' footprints of one view, bucketed by image tile.
pub(super) struct Footprints {
    items: Vec<Footprint>,
    tiles_x: u32,
    tiles: Vec<Vec<u32>>,
}

/// A footprint's part of one pixel.
pub(super) struct PixelCover<'f> {
    footprint: &'f Footprint,
    /// The area of the footprint inside the pixel (a fraction of the pixel, 0..=1).
    pub(super) area: f64,
    /// The footprint clipped to the pixel.
    clipped: Vec<DVec2>,
}

impl Footprints {
    /// The footprints of every polygon of `scene` that emits uniformly (no emissive texture)
    /// and shows its front to the camera, for an image of `width` x `height`.
    pub(super) fn of_view(scene: &Scene, cam: &Camera, (width, height): (u32, u32)) -> Footprints {
        let tiles_x = width.div_ceil(TILE);
        let tiles_y = height.div_ceil(TILE);
        let mut out =
            Footprints { items: Vec::new(), tiles_x, tiles: vec![Vec::new(); (tiles_x * tiles_y) as usize] };
        for (i, poly) in scene.polygons.iter().enumerate() {
            if poly.emission.is_black() || scene.material_of(poly).emissive_texture.is_some() {
                continue;
            }
            if poly.normal.dot(cam.position - poly.vertices[0]) <= 0.0 {
                continue;
            }
            let Some(fp) = project(cam, i as u32, poly.corners(), (width, height)) else { continue };
            let [x0, y0, x1, y1] = fp.bounds;
            if x1 <= 0.0 || y1 <= 0.0 || x0 >= f64::from(width) || y0 >= f64::from(height) {
                continue;
            }
            let tile = |v: f64, n: u32| ((v.max(0.0) / f64::from(TILE)) as u32).min(n - 1);
            let id = out.items.len() as u32;
            for ty in tile(y0, tiles_y)..=tile(y1, tiles_y) {
                for tx in tile(x0, tiles_x)..=tile(x1, tiles_x) {
                    out.tiles[(ty * tiles_x + tx) as usize].push(id);
                }
            }
            out.items.push(fp);
        }
        out
    }

    /// The footprints that cover part of pixel `(x, y)`, with that part.
    pub(super) fn in_pixel(&self, (x, y): (u32, u32)) -> Vec<PixelCover<'_>> {
        let Some(list) = self.tiles.get(((y / TILE) * self.tiles_x + x / TILE) as usize) else {
            return Vec::new();
        };
        let (px, py) = (f64::from(x), f64::from(y));
        list.iter()
            .map(|&i| &self.items[i as usize])
            .filter(|f| {
                f.bounds[0] < px + 1.0 && f.bounds[2] > px && f.bounds[1] < py + 1.0 && f.bounds[3] > py
            })
            .filter_map(|footprint| {
                let clipped = clip_to_square(&footprint.corners, DVec2::new(px, py));
                let area = polygon_area(&clipped);
                (area > 0.0).then_some(PixelCover { footprint, area: area.min(1.0), clipped })
            })
            .collect()
    }
}

impl Footprint {
    /// Whether pixel-coordinate point `p` lies inside, farther than `margin` pixels from every
    /// edge: a sample that close to an edge may meet either side once the ray is traced.
    fn contains(&self, p: DVec2, margin: f64) -> bool {
        let n = self.corners.len();
        (0..n).all(|i| {
            let (a, b) = (self.corners[i], self.corners[(i + 1) % n]);
            let e = b - a;
            e.perp_dot(p - a) > margin * e.length()
        })
    }
}

/// The image of input polygon `polygon` (planar, front facing, its `corners`) in pixel
/// coordinates, clipped to the part in front of the eye; `None` when nothing of it is in front
/// or it is seen edge on.
fn project(cam: &Camera, polygon: u32, corners: &[Vec3], (width, height): (u32, u32)) -> Option<Footprint> {
    let right = cam.right().as_dvec3();
    let (forward, up) = (cam.forward.as_dvec3(), cam.up.as_dvec3());
    let eye = cam.position.as_dvec3();
    let h = (0.5 * f64::from(cam.yfov)).tan();
    let w = h * f64::from(width) / f64::from(height);
    let local: Vec<glam::DVec3> = corners
        .iter()
        .map(|c| {
            let d = c.as_dvec3() - eye;
            glam::DVec3::new(d.dot(right), d.dot(up), d.dot(forward))
        })
        .collect();
    // Clip at a depth relative to the polygon's own, so the clip does not depend on the
    // scene's scale; what lies nearer than a millionth of the far corner's depth projects far
    // outside any image anyway.
    let far = local.iter().map(|p| p.z).fold(0.0, f64::max);
    if far <= 0.0 {
        return None;
    }
    let near = far * 1e-6;
    let mut front = Vec::with_capacity(local.len() + 1);
    for i in 0..local.len() {
        let (a, b) = (local[i], local[(i + 1) % local.len()]);
        if a.z >= near {
            front.push(a);
        }
        if (a.z >= near) != (b.z >= near) {
            front.push(a + (b - a) * ((near - a.z) / (b.z - a.z)));
        }
    }
    let mut pts: Vec<DVec2> = front
        .iter()
        .map(|p| {
            let sx = (p.x / (p.z * w) + 1.0) * 0.5;
            let sy = (1.0 - p.y / (p.z * h)) * 0.5;
            DVec2::new(sx * f64::from(width), sy * f64::from(height))
        })
        .collect();
    let area = signed_area(&pts);
    if area.abs() < 1e-12 || pts.len() < 3 {
        return None;
    }
    if area < 0.0 {
        pts.reverse();
    }
    let (mut lo, mut hi) = (DVec2::splat(f64::INFINITY), DVec2::splat(f64::NEG_INFINITY));
    for p in &pts {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    Some(Footprint { polygon, corners: pts, bounds: [lo.x, lo.y, hi.x, hi.y] })
}

/// Twice-halved shoelace: the signed area, positive for counter-clockwise corners.
fn signed_area(pts: &[DVec2]) -> f64 {
    let n = pts.len();
    0.5 * (0..n).map(|i| pts[i].perp_dot(pts[(i + 1) % n])).sum::<f64>()
}

/// The area of a convex polygon (any orientation).
fn polygon_area(pts: &[DVec2]) -> f64 {
    if pts.len() < 3 {
        0.0
    } else {
        signed_area(pts).abs()
    }
}

/// A convex polygon clipped to the unit square at `origin` (Sutherland-Hodgman, one side at a
/// time).
fn clip_to_square(poly: &[DVec2], origin: DVec2) -> Vec<DVec2> {
    let mut pts = poly.to_vec();
    // Each side as (axis, bound, keep the side above the bound).
    for (axis, bound, above) in
        [(0, origin.x, true), (0, origin.x + 1.0, false), (1, origin.y, true), (1, origin.y + 1.0, false)]
    {
        if pts.is_empty() {
            break;
        }
        let inside = |p: DVec2| if above { p[axis] >= bound } else { p[axis] <= bound };
        let mut out = Vec::with_capacity(pts.len() + 2);
        for i in 0..pts.len() {
            let (a, b) = (pts[i], pts[(i + 1) % pts.len()]);
            if inside(a) {
                out.push(a);
            }
            if inside(a) != inside(b) {
                let t = (bound - a[axis]) / (b[axis] - a[axis]);
                let mut q = a + (b - a) * t;
                q[axis] = bound;
                out.push(q);
            }
        }
        pts = out;
    }
    pts
}

/// A point of convex polygon `poly` for `u` in [0, 1)², uniform over its area: a triangle of
/// its fan picked by `u.x`, a point of that triangle by the rest.
fn point_in(poly: &[DVec2], u: DVec2) -> DVec2 {
    let n = poly.len();
    let areas: Vec<f64> =
        (1..n - 1).map(|i| 0.5 * (poly[i] - poly[0]).perp_dot(poly[i + 1] - poly[0]).abs()).collect();
    let total: f64 = areas.iter().sum();
    let mut pick = u.x * total;
    for (i, &a) in areas.iter().enumerate() {
        if pick < a || i == areas.len() - 1 {
            let s = (pick / a.max(1e-300)).clamp(0.0, 1.0);
            // Square-root warp of the unit square onto the triangle.
            let r = s.sqrt();
            let (b1, b2) = (r * (1.0 - u.y), r * u.y);
            return poly[0] + (poly[i + 1] - poly[0]) * b1 + (poly[i + 2] - poly[0]) * b2;
        }
        pick -= a;
    }
    poly[0]
}

/// Rays per side drawn inside an emitter's part of a pixel to see how much of it is hidden,
/// when too few of the pixel's own samples fall there.
const HIDDEN_SIDE: u32 = 4;

/// How the samples of a pixel on an emitter's edge are re-weighed so that each emitter counts
/// its exact visible coverage and the rest of the pixel the remainder (or, on a silhouette
/// between other surfaces, each surface the share dense eye rays found it covers).
pub(super) struct CoverWeights {
    /// Per emitter (per surface, for [`CoverWeights::from_dense`]): its polygon, the factor on
    /// the terms of the samples that met it, and the coverage to add as bare emission when no
    /// sample met it.
    polygons: Vec<(u32, f32, f32)>,
    /// The factor on every other sample's terms.
    background: f32,
}

impl CoverWeights {
    /// The factor on the terms of a sample that met `polygon` (`None`: met nothing).
    pub(super) fn factor(&self, polygon: Option<u32>) -> f32 {
        polygon.and_then(|p| self.polygons.iter().find(|e| e.0 == p)).map_or(self.background, |e| e.1)
    }

    /// Weights that give each surface a pixel's samples met the share of the pixel that
    /// `dense`, many more eye rays, found it covers: where a pixel straddles a silhouette its
    /// value is mostly that share, and its few shaded samples estimate it poorly. A surface the
    /// dense rays met and no sample did is left out, the others scaled up to fill the pixel.
    pub(super) fn from_dense(seen: &[Option<u32>], dense: &[Option<u32>]) -> CoverWeights {
        let mut kinds: Vec<(Option<u32>, usize, usize)> = Vec::new();
        for s in seen {
            match kinds.iter_mut().find(|k| k.0 == *s) {
                Some(k) => k.1 += 1,
                None => kinds.push((*s, 1, 0)),
            }
        }
        for d in dense {
            if let Some(k) = kinds.iter_mut().find(|k| k.0 == *d) {
                k.2 += 1;
            }
        }
        let met: usize = kinds.iter().map(|k| k.2).sum();
        let factor = |count: usize, hits: usize| {
            if met == 0 {
                1.0
            } else {
                (hits as f64 / met as f64 * seen.len() as f64 / count as f64) as f32
            }
        };
        CoverWeights {
            polygons: kinds.iter().filter_map(|k| Some((k.0?, factor(k.1, k.2), 0.0))).collect(),
            background: kinds.iter().find(|k| k.0.is_none()).map_or(1.0, |k| factor(k.1, k.2)),
        }
    }

    /// The emitters no sample met, with the coverage each must add.
    pub(super) fn unseen(&self) -> impl Iterator<Item = (u32, f32)> + '_ {
        self.polygons.iter().filter(|e| e.2 > 0.0).map(|e| (e.0, e.2))
    }
}

/// The weights of a pixel's `seen.len()` samples (the polygon each met, at pixel-coordinate
/// `positions`) given the emitters' exact parts of the pixel `covers`. An emitter's visible
/// coverage is its area in the pixel times the share of the samples inside its footprint that
/// meet it (the rest is hidden by something nearer); with fewer than a pass of such samples,
/// `HIDDEN_SIDE²` rays of `trace` drawn in the footprint's part decide the share.
pub(super) fn cover_weights(
    covers: &[PixelCover<'_>],
    seen: &[Option<u32>],
    positions: &[DVec2],
    rng: &mut Rng,
    mut trace: impl FnMut(DVec2) -> Option<u32>,
) -> CoverWeights {
    let n = seen.len() as f64;
    // A sample this close to a footprint's edge (in pixels) may meet either side once traced.
    let margin = 1e-4;
    let mut emitters: Vec<(u32, f64, usize)> = covers
        .iter()
        .map(|c| {
            let e = c.footprint.polygon;
            let (mut inside, mut met) = (0usize, 0usize);
            for (p, s) in positions.iter().zip(seen) {
                if c.footprint.contains(*p, margin) {
                    inside += 1;
                    met += usize::from(*s == Some(e));
                }
            }
            let rays = (HIDDEN_SIDE * HIDDEN_SIDE) as usize;
            if inside < rays {
                (inside, met) = (rays, 0);
                for k in 0..HIDDEN_SIDE * HIDDEN_SIDE {
                    let u = DVec2::new(
                        (f64::from(k % HIDDEN_SIDE) + f64::from(rng.next_f32())) / f64::from(HIDDEN_SIDE),
                        (f64::from(k / HIDDEN_SIDE) + f64::from(rng.next_f32())) / f64::from(HIDDEN_SIDE),
                    );
                    met += usize::from(trace(point_in(&c.clipped, u)) == Some(e));
                }
            }
            let count = seen.iter().filter(|s| **s == Some(e)).count();
            (e, c.area * met as f64 / inside as f64, count)
        })
        .collect();
    let total: f64 = emitters.iter().map(|e| e.1).sum();
    if total > 1.0 {
        // Footprints overlap where one emitter is behind another: the hidden shares already
        // say which is seen, so only rounding is left to take out.
        for e in &mut emitters {
            e.1 /= total;
        }
    }
    let covered: f64 = emitters.iter().map(|e| e.1).sum();
    let counted: usize = emitters.iter().map(|e| e.2).sum();
    let rest = seen.len() - counted;
    CoverWeights {
        polygons: emitters
            .into_iter()
            .map(|(e, c, k)| if k > 0 { (e, (c * n / k as f64) as f32, 0.0) } else { (e, 0.0, c as f32) })
            .collect(),
        background: if rest > 0 { ((1.0 - covered) * n / rest as f64) as f32 } else { 1.0 },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, s: f64) -> Vec<DVec2> {
        vec![DVec2::new(x0, y0), DVec2::new(x0 + s, y0), DVec2::new(x0 + s, y0 + s), DVec2::new(x0, y0 + s)]
    }

    /// The dense rays' shares replace the samples' counts, the pixel still sums to one, and a
    /// surface only the dense rays met is left out with the rest scaled to fill the pixel.
    #[test]
    fn dense_weights_give_each_surface_the_share_the_dense_rays_found() {
        let seen: Vec<Option<u32>> = std::iter::repeat_n(Some(3), 9)
            .chain(std::iter::repeat_n(Some(5), 23))
            .chain([None; 4])
            .collect();
        // Dense: 40% polygon 3, 40% polygon 5, 10% escaped, 10% polygon 8 (no sample met it).
        let dense: Vec<Option<u32>> = std::iter::repeat_n(Some(3), 40)
            .chain(std::iter::repeat_n(Some(5), 40))
            .chain([None; 10])
            .chain(std::iter::repeat_n(Some(8), 10))
            .collect();
        let w = CoverWeights::from_dense(&seen, &dense);
        let n = seen.len() as f32;
        let share = |p: Option<u32>, count: f32| w.factor(p) * count / n;
        assert!((share(Some(3), 9.0) - 40.0 / 90.0).abs() < 1e-5, "{}", share(Some(3), 9.0));
        assert!((share(Some(5), 23.0) - 40.0 / 90.0).abs() < 1e-5);
        assert!((share(None, 4.0) - 10.0 / 90.0).abs() < 1e-5);
        let total: f32 = seen.iter().map(|s| w.factor(*s)).sum::<f32>() / n;
        assert!((total - 1.0).abs() < 1e-5, "{total}");
        assert_eq!(w.unseen().count(), 0);
    }

    #[test]
    fn a_polygon_clipped_to_a_pixel_keeps_the_area_inside_it() {
        // A 2x2 square from (0.25, 0.5): a quarter past the pixel's left edge is outside, the
        // half below its bottom too: 0.75 x 0.5 inside.
        let clipped = clip_to_square(&square(0.25, 0.5, 2.0), DVec2::ZERO);
        assert!((polygon_area(&clipped) - 0.375).abs() < 1e-12, "{clipped:?}");
        // The triangle (0,0) (1,0) (0,1) covers half the pixel exactly, and none of its
        // right neighbour.
        let tri = vec![DVec2::new(0.0, 0.0), DVec2::new(1.0, 0.0), DVec2::new(0.0, 1.0)];
        assert!((polygon_area(&clip_to_square(&tri, DVec2::ZERO)) - 0.5).abs() < 1e-12);
        assert!(polygon_area(&clip_to_square(&tri, DVec2::new(1.0, 0.0))) < 1e-12);
        // A polygon holding the pixel covers all of it.
        assert!(
            (polygon_area(&clip_to_square(&square(-3.0, -3.0, 10.0), DVec2::new(2.0, 1.0))) - 1.0).abs()
                < 1e-12
        );
    }

    #[test]
    fn a_thin_sliver_covers_its_width_however_small() {
        for width in [1e-1, 1e-3, 1e-6] {
            let sliver = vec![
                DVec2::new(-1.0, 0.0),
                DVec2::new(2.0, 0.0),
                DVec2::new(2.0, width),
                DVec2::new(-1.0, width),
            ];
            let a = polygon_area(&clip_to_square(&sliver, DVec2::ZERO));
            assert!((a - width).abs() < 1e-9 * width.max(1e-3), "width {width}: area {a}");
        }
    }

    #[test]
    fn the_footprint_of_a_square_facing_the_camera_is_its_perspective_image() {
        // A unit-half-size square at depth 2 under a 90 degree field of view: the image plane
        // at depth 2 spans [-2, 2], so the square spans a quarter of the width, centred.
        let cam = Camera {
            position: Vec3::ZERO,
            forward: Vec3::NEG_Z,
            up: Vec3::Y,
            yfov: std::f32::consts::FRAC_PI_2,
        };
        let corners = [
            Vec3::new(-0.5, -0.5, -2.0),
            Vec3::new(0.5, -0.5, -2.0),
            Vec3::new(0.5, 0.5, -2.0),
            Vec3::new(-0.5, 0.5, -2.0),
        ];
        let fp = project(&cam, 0, &corners, (64, 64)).expect("in front");
        let [x0, y0, x1, y1] = fp.bounds;
        for (got, want) in [(x0, 24.0), (x1, 40.0), (y0, 24.0), (y1, 40.0)] {
            assert!((got - want).abs() < 1e-5, "bounds {:?}", fp.bounds);
        }
        assert!((polygon_area(&fp.corners) - 256.0).abs() < 1e-3);
        assert!(fp.contains(DVec2::new(32.0, 32.0), 0.1) && !fp.contains(DVec2::new(24.05, 32.0), 0.1));
        // Behind the eye: nothing.
        let behind = corners.map(|c| Vec3::new(c.x, c.y, -c.z));
        assert!(project(&cam, 0, &behind, (64, 64)).is_none());
    }

    #[test]
    fn the_footprint_does_not_depend_on_the_scene_scale() {
        let cam = |s: f32| Camera {
            position: Vec3::new(0.3, 0.2, 1.0) * s,
            forward: Vec3::NEG_Z,
            up: Vec3::Y,
            yfov: 0.8,
        };
        let corners = |s: f32| {
            [Vec3::new(-0.5, 0.4, -2.0) * s, Vec3::new(0.7, 0.45, -2.1) * s, Vec3::new(0.2, 0.9, -2.3) * s]
        };
        let base = project(&cam(1.0), 0, &corners(1.0), (256, 256)).expect("in front");
        for s in [1e-3f32, 1e4] {
            let fp = project(&cam(s), 0, &corners(s), (256, 256)).expect("in front");
            for (a, b) in fp.corners.iter().zip(&base.corners) {
                assert!((*a - *b).length() < 1e-3, "scale {s}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn points_drawn_in_a_polygon_fall_inside_it_and_spread_by_area() {
        let poly =
            vec![DVec2::new(0.0, 0.0), DVec2::new(3.0, 0.0), DVec2::new(3.0, 1.0), DVec2::new(0.0, 1.0)];
        let fp = Footprint { polygon: 0, corners: poly.clone(), bounds: [0.0, 0.0, 3.0, 1.0] };
        let n = 64;
        let mut left = 0;
        for i in 0..n {
            for j in 0..n {
                let p = point_in(&poly, DVec2::new((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64));
                assert!(fp.contains(p, -1e-9), "{p}");
                left += usize::from(p.x < 1.5);
            }
        }
        let share = left as f64 / (n * n) as f64;
        assert!((share - 0.5).abs() < 0.02, "left half holds {share} of the points");
    }
}
