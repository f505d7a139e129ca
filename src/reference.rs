//! An unbiased Monte Carlo path tracer of the same scene model and BRDF as the solver: the
//! yardstick that tests and benchmarks measure the hierarchical renderer against. It is never
//! used to make the service's images. It is one file of some 600 lines on purpose: a reader
//! checking the yardstick should find the whole estimator, and nothing of the solver's, in one
//! place.
//!
//! # Model
//! Exactly the scene conventions of `docs/CONTRACTS.md` ("Scene conventions"): every
//! [`Polygon`] is one-sided (a back face blocks light and ends the path black), emitters emit
//! their radiance uniformly and diffusely from the front face only, and materials reflect by
//! the paper's `fr = ρd/π + ρs fg(α)` (section 4.1), `fg` being [`crate::brdf::glossy_lobe`]
//! with its horizon clamp. A ray that leaves the scene sees the sky when the scene has one,
//! and nothing otherwise; punctual lights are sampled as the emitters are.
//!
//! # Estimator
//! Next-event estimation on the area emitters (an emitter picked with probability proportional
//! to area times luminance, a uniform point on it, a shadow ray) combined by the power
//! heuristic (Veach 1997, section 9.2) with BRDF sampling: a cosine lobe for the Lambertian part
//! and the Blinn half-vector distribution `(α+1)/(2π) cos^α θm` for the glossy part, the lobe
//! chosen by the ratio of the max-channel reflectances. Russian roulette after three bounces
//! keeps long paths cheap without bias; `max_depth` caps them (the energy lost past 64 bounces
//! is below `albedo^64` of the image).
//!
//! # Camera and pixels
//! The hierarchical renderer's pinhole camera and box filter: pixel `(x, y)` averages the
//! radiance along [`Camera::ray_direction`] at image-plane points `((x+ξ1)/W, (y+ξ2)/H)`, `ξ`
//! jittered over a grid of cells holding two samples each when the sample count is even
//! (uniform when odd). Every pixel draws from its own stream seeded by `(seed, x, y)`, so the
//! image does not depend on the thread count.
//!
//! [`Camera::ray_direction`]: crate::scene::Camera::ray_direction

use std::f64::consts::PI;

use glam::{DVec3, Vec2, Vec3};
use rayon::prelude::*;

use crate::geometry::light_query::light_at;
use crate::geometry::patch::polygon_uv;
use crate::geometry::{PatchGeom, Tracer};
use crate::render::image::Image;
use crate::rgb::Rgb;
use crate::sampling::{hash_words, Rng};
use crate::scene::{Material, Polygon, Scene};

/// Bounces after which Russian roulette starts.
const ROULETTE_DEPTH: u32 = 3;

/// Settings of a reference render (the yardstick of tests and benchmarks).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ReferenceParams {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Samples per pixel (at least one is taken).
    pub spp: u32,
    /// Seed of every random stream: renders with different seeds have independent noise.
    pub seed: u64,
    /// Most scattering events on a path (Russian roulette ends most paths long before).
    pub max_depth: u32,
}

impl Default for ReferenceParams {
    /// 256x256 pixels, 64 samples per pixel, seed 1, at most 64 bounces.
    fn default() -> Self {
        ReferenceParams { width: 256, height: 256, spp: 64, seed: 1, max_depth: 64 }
    }
}

/// Render `scene` seen by its camera: the converged answer plus Monte Carlo noise.
///
/// A yardstick for tests and benchmarks, never used for the service's images. `cancel` is
/// polled on the calling thread between bands of rows (about one row per worker thread);
/// `None` when it returned true.
pub fn render_reference(
    scene: &Scene,
    tracer: &Tracer,
    params: &ReferenceParams,
    cancel: &dyn Fn() -> bool,
) -> Option<Image> {
    render_reference_with_variance(scene, tracer, params, cancel).map(|(image, _)| image)
}

/// As [`render_reference`], also returning per pixel and channel the variance of the pixel
/// mean (the sample variance over the `spp` samples, divided by `spp`).
///
/// Tests subtract it from a squared error to remove the reference's own noise. It is unbiased:
/// with an even `spp` it comes from the differences between the two samples of each pixel cell
/// (the stratified mean's own variance, which the plain sample variance over `spp` would
/// overstate on edges); with an odd `spp` it is the sample variance over `spp`. Infinite when
/// only one sample was taken.
pub fn render_reference_with_variance(
    scene: &Scene,
    tracer: &Tracer,
    params: &ReferenceParams,
    cancel: &dyn Fn() -> bool,
) -> Option<(Image, Image)> {
    let (width, height) = (params.width, params.height);
    let mut image = Image::new(width, height);
    let mut variance = Image::new(width, height);
    let integrator = Integrator::new(scene, tracer, params.max_depth);
    let aspect = width as f32 / height.max(1) as f32;
    // `cancel` need not be `Sync`, so it is polled here, between parallel bands of rows.
    let band = rayon::current_num_threads().max(1) as u32;
    let mut y0 = 0;
    while y0 < height {
        if cancel() {
            return None;
        }
        let y1 = y0.saturating_add(band).min(height);
        let first = y0 as usize * width as usize;
        let last = y1 as usize * width as usize;
        let band_pixels: Vec<(Rgb, Rgb)> = (first..last)
            .into_par_iter()
            .map(|i| {
                let (x, y) = ((i % width as usize) as u32, (i / width as usize) as u32);
                integrator.pixel(x, y, width, height, aspect, params)
            })
            .collect();
        for (k, (mean, var)) in band_pixels.into_iter().enumerate() {
            image.pixels[first + k] = mean;
            variance.pixels[first + k] = var;
        }
        y0 = y1;
    }
    if cancel() {
        return None;
    }
    Some((image, variance))
}

/// The path tracer proper: the scene, its ray caster and its emitters.
struct Integrator<'a> {
    scene: &'a Scene,
    tracer: &'a Tracer,
    lights: LightSampler,
    max_depth: u32,
}

impl<'a> Integrator<'a> {
    fn new(scene: &'a Scene, tracer: &'a Tracer, max_depth: u32) -> Self {
        Integrator { scene, tracer, lights: LightSampler::new(scene), max_depth }
    }

    /// Mean and variance of the mean of pixel `(x, y)`.
    fn pixel(
        &self,
        x: u32,
        y: u32,
        width: u32,
        height: u32,
        aspect: f32,
        params: &ReferenceParams,
    ) -> (Rgb, Rgb) {
        let spp = params.spp.max(1);
        let mut rng = Rng::new(hash_words(&[params.seed, u64::from(x), u64::from(y)]));
        let strata = PixelStrata::new(spp);
        let camera = &self.scene.camera;
        let mut sum = [0.0f64; 3];
        let mut sum_sq = [0.0f64; 3];
        let mut pair_sq = [0.0f64; 3];
        let mut previous = [0.0f64; 3];
        for s in 0..spp {
            let (xi1, xi2) = strata.point(s, rng.next_f32(), rng.next_f32());
            let sx = (x as f32 + xi1) / width as f32;
            let sy = (y as f32 + xi2) / height as f32;
            let dir = camera.ray_direction(sx, sy, aspect);
            let mut l = self.radiance(camera.position, dir, &mut rng);
            // The guards below should make this impossible; one bad sample must not poison
            // the image.
            if !l.is_finite() {
                l = Rgb::BLACK;
            }
            for (c, v) in l.to_array().into_iter().enumerate() {
                let v = f64::from(v);
                sum[c] += v;
                sum_sq[c] += v * v;
                if s % 2 == 1 {
                    pair_sq[c] += (v - previous[c]) * (v - previous[c]);
                }
                previous[c] = v;
            }
        }
        let n = f64::from(spp);
        let mean = sum.map(|s| s / n);
        let var = std::array::from_fn(|c| strata.variance_of_mean(n, mean[c], sum_sq[c], pair_sq[c]));
        (Rgb::from_array(mean.map(|m| m as f32)), Rgb::from_array(var))
    }

    /// Radiance arriving at `origin` from direction `-dir` (`dir` unit).
    fn radiance(&self, mut origin: Vec3, mut dir: Vec3, rng: &mut Rng) -> Rgb {
        let eps = self.tracer.epsilon();
        let mut radiance = Rgb::BLACK;
        let mut throughput = Rgb::splat(1.0);
        // Solid-angle pdf of the BRDF sample that made the current ray; `None` for the camera
        // ray, whose direct view of an emitter is the only estimate of that light.
        let mut bsdf_pdf: Option<f64> = None;
        let mut depth = 0u32;
        loop {
            let Some(hit) = self.tracer.intersect(origin, dir, 0.0) else {
                // Leaving the scene: the sky, if there is one (reached by BRDF sampling alone).
                radiance += throughput * self.sky(dir);
                break;
            };
            if !hit.front {
                break;
            }
            let Some(poly) = self.scene.polygons.get(hit.polygon as usize) else {
                break;
            };
            if !poly.emission.is_black() {
                let weight = match bsdf_pdf {
                    None => 1.0,
                    Some(pb) => {
                        let cos_y = f64::from(-poly.normal.dot(dir));
                        let pl = self.lights.area_pdf(hit.polygon) * f64::from(hit.t) * f64::from(hit.t)
                            / cos_y.max(f64::MIN_POSITIVE);
                        power_heuristic(pb, pl)
                    }
                };
                radiance += throughput * self.emitted(poly, hit.point) * weight as f32;
            }
            if depth >= self.max_depth {
                break;
            }
            let Some(m) = self.scene.materials.get(poly.material.0 as usize) else {
                break;
            };
            let textured = m.base_texture.is_some();
            let smooth = poly.normals[0] != Vec3::ZERO;
            let uv = if textured || smooth { polygon_uv(poly, hit.point) } else { Vec2::ZERO };
            let diffuse = if textured { self.scene.diffuse_at(poly, uv).0 } else { m.diffuse };
            let Some(bsdf) = Bsdf::with_diffuse(m, diffuse) else {
                break;
            };
            // The BRDF about the shading normal; directions below the geometric surface carry
            // nothing.
            let ng = poly.normal;
            let n = if smooth { poly.shading_normal(uv) } else { ng }.as_dvec3();
            let wo = (-dir).as_dvec3();
            let x = hit.point;
            let x_off = x + poly.normal * eps;

            radiance += throughput * self.next_event(&bsdf, x, x_off, (ng, n), wo, rng);
            radiance += throughput * self.punctual(&bsdf, x, (ng, n), wo);

            if depth >= ROULETTE_DEPTH {
                let q = throughput.max_channel().clamp(0.05, 0.95);
                if rng.next_f32() >= q {
                    break;
                }
                throughput = throughput / q;
            }

            let Some(wi) = bsdf.sample(n, wo, rng) else {
                break;
            };
            let wi32 = wi.as_vec3().normalize_or_zero();
            let wi = wi32.as_dvec3();
            let cos_i = n.dot(wi);
            let (f, pdf) = bsdf.eval(n, wo, wi);
            if !(cos_i > 0.0 && pdf > 0.0 && pdf.is_finite()) || f.is_black() || ng.dot(wi32) <= 0.0 {
                break;
            }
            throughput = throughput * f * (cos_i / pdf) as f32;
            if !throughput.is_finite() || throughput.is_black() {
                break;
            }
            bsdf_pdf = Some(pdf);
            origin = x_off;
            dir = wi32;
            depth += 1;
        }
        radiance
    }

    /// The radiance emitting polygon `poly` sends from its point `x` (its emissive texel there).
    fn emitted(&self, poly: &Polygon, x: Vec3) -> Rgb {
        match self.scene.material_of(poly).emissive_texture {
            Some(_) => poly.emission * self.scene.emission_ratio(poly, polygon_uv(poly, x)),
            None => poly.emission,
        }
    }

    /// The sky's radiance along `dir`.
    fn sky(&self, dir: Vec3) -> Rgb {
        self.scene
            .lights
            .iter()
            .filter(|l| l.shape.is_sky())
            .map(|l| l.intensity * l.shape.sky_weight(dir))
            .sum()
    }

    /// Light from every punctual light reflected at `x` towards `wo` (a point cannot be hit by
    /// a BRDF sample, so this is its only estimate).
    fn punctual(&self, bsdf: &Bsdf, x: Vec3, (ng, n): (Vec3, DVec3), wo: DVec3) -> Rgb {
        let mut sum = Rgb::BLACK;
        let n32 = n.as_vec3();
        for light in self.scene.lights.iter().filter(|l| !l.shape.is_sky()) {
            if let Some((wi, e)) = light_at(self.tracer, &light.shape, x, ng, n32) {
                let (f, _) = bsdf.eval(n, wo, wi.as_dvec3());
                sum += f * light.intensity * e;
            }
        }
        sum
    }

    /// Light from one emitter sample reflected at `x` towards `wo`, MIS-weighted against
    /// BRDF sampling (without the path throughput).
    fn next_event(
        &self,
        bsdf: &Bsdf,
        x: Vec3,
        x_off: Vec3,
        (ng, n): (Vec3, DVec3),
        wo: DVec3,
        rng: &mut Rng,
    ) -> Rgb {
        let Some((j, y)) = self.lights.sample(self.scene, rng) else {
            return Rgb::BLACK;
        };
        let Some(light) = self.scene.polygons.get(j as usize) else {
            return Rgb::BLACK;
        };
        let d = (y - x).as_dvec3();
        let dist2 = d.length_squared();
        if dist2.is_nan() || dist2 <= 0.0 {
            return Rgb::BLACK;
        }
        let wi = d / dist2.sqrt();
        let cos_x = n.dot(wi);
        let cos_y = -light.normal.as_dvec3().dot(wi);
        if cos_x <= 0.0 || cos_y <= 0.0 || ng.as_dvec3().dot(wi) <= 0.0 {
            return Rgb::BLACK;
        }
        let (f, pdf_b) = bsdf.eval(n, wo, wi);
        if f.is_black() || !self.tracer.visible(x_off, y) {
            return Rgb::BLACK;
        }
        let pdf_l = self.lights.area_pdf(j) * dist2 / cos_y;
        if !(pdf_l > 0.0 && pdf_l.is_finite()) {
            return Rgb::BLACK;
        }
        let w = power_heuristic(pdf_l, pdf_b);
        f * self.emitted(light, y) * (w * cos_x / pdf_l) as f32
    }
}

/// Where in the pixel each sample goes: with an even sample count, a `kx` by `ky` grid of
/// jittered cells holding two independent samples each, so that the variance of the stratified
/// mean can be estimated without bias from the differences within cells (one sample per cell
/// would converge faster on edges but leave that variance unknowable: the plain sample variance
/// overstates it many times over on a pixel that straddles an emitter's edge). An odd count
/// samples the pixel uniformly.
struct PixelStrata {
    kx: u32,
    ky: u32,
    paired: bool,
}

impl PixelStrata {
    fn new(spp: u32) -> Self {
        if spp % 2 == 1 {
            return PixelStrata { kx: 1, ky: 1, paired: false };
        }
        let cells = spp / 2;
        // The most nearly square factorisation, wider than tall.
        let root = (f64::from(cells).sqrt().ceil() as u32).max(1);
        let kx = (root..=cells).find(|k| cells.is_multiple_of(*k)).unwrap_or(cells);
        PixelStrata { kx, ky: cells / kx, paired: true }
    }

    /// The image-plane offset in [0, 1)^2 of sample `s` for jitter `(j1, j2)` uniform in [0, 1).
    fn point(&self, s: u32, j1: f32, j2: f32) -> (f32, f32) {
        if !self.paired {
            return (j1, j2);
        }
        let cell = s / 2;
        (((cell % self.kx) as f32 + j1) / self.kx as f32, ((cell / self.kx) as f32 + j2) / self.ky as f32)
    }

    /// Variance of the mean of `n` samples of mean `mean`, from their sum of squares and, when
    /// paired, the sum of squared differences within cells.
    fn variance_of_mean(&self, n: f64, mean: f64, sum_sq: f64, pair_sq: f64) -> f32 {
        if n < 2.0 {
            return f32::INFINITY;
        }
        let v = if self.paired {
            // Each cell's mean has variance σ²/2, estimated by (a - b)²/4; the pixel mean
            // averages n/2 cells.
            let cells = 0.5 * n;
            pair_sq / 4.0 / (cells * cells)
        } else {
            (sum_sq - n * mean * mean).max(0.0) / (n * (n - 1.0))
        };
        v as f32
    }
}

/// Veach's power heuristic (β = 2) for the sample of pdf `p` against a strategy of pdf `q`,
/// written as a ratio so huge pdfs of sharp lobes cannot overflow.
fn power_heuristic(p: f64, q: f64) -> f64 {
    if p.is_nan() || p <= 0.0 {
        return 0.0;
    }
    let r = q / p;
    if !r.is_finite() {
        return 0.0;
    }
    1.0 / (1.0 + r * r)
}

/// Emitter selection for next-event estimation: probability proportional to area times
/// luminance of the emitted radiance, then a uniform point on the polygon.
struct LightSampler {
    /// Emitting polygons and the running sum of their weights.
    emitters: Vec<(u32, f64)>,
    /// Per polygon: the pick probability over the polygon's area, the area pdf of a light
    /// sample landing at a point of it (0 for polygons never picked).
    area_pdf: Vec<f64>,
}

impl LightSampler {
    fn new(scene: &Scene) -> Self {
        let weight = |p: &Polygon| {
            let w = f64::from(p.area) * f64::from(p.emission.luminance());
            if w.is_finite() && w > 0.0 {
                w
            } else {
                0.0
            }
        };
        let total: f64 = scene.polygons.iter().map(weight).sum();
        let mut emitters = Vec::new();
        let mut area_pdf = vec![0.0; scene.polygons.len()];
        if total > 0.0 && total.is_finite() {
            let mut running = 0.0;
            for (i, p) in scene.polygons.iter().enumerate() {
                let w = weight(p);
                if w > 0.0 {
                    running += w;
                    emitters.push((i as u32, running));
                    area_pdf[i] = w / total / f64::from(sampled_area(p));
                }
            }
        }
        LightSampler { emitters, area_pdf }
    }

    /// The area pdf with which [`LightSampler::sample`] lands at a point of polygon `i`.
    fn area_pdf(&self, i: u32) -> f64 {
        self.area_pdf.get(i as usize).copied().unwrap_or(0.0)
    }

    /// An emitter and a uniform point on it.
    fn sample(&self, scene: &Scene, rng: &mut Rng) -> Option<(u32, Vec3)> {
        let total = self.emitters.last()?.1;
        let u = f64::from(rng.next_f32()) * total;
        let k = self.emitters.partition_point(|&(_, c)| c <= u).min(self.emitters.len() - 1);
        let i = self.emitters[k].0;
        let poly = scene.polygons.get(i as usize)?;
        let uv = Vec2::new(rng.next_f32(), rng.next_f32());
        let pick = rng.next_f32();
        Some((i, uniform_point(i, poly, uv, pick)))
    }
}

/// The two triangles `v0 v1 v2` and `v0 v2 v3` a quad is sampled as (the tracer's split).
fn quad_halves(poly: &Polygon) -> (f32, f32) {
    let [a, b, c, d] = poly.vertices;
    let a1 = 0.5 * (b - a).cross(c - a).length();
    let a2 = 0.5 * (c - a).cross(d - a).length();
    (a1, a2)
}

/// The area over which [`uniform_point`] spreads its points.
fn sampled_area(poly: &Polygon) -> f32 {
    if poly.is_triangle() {
        poly.area
    } else {
        let (a1, a2) = quad_halves(poly);
        a1 + a2
    }
}

/// A uniformly distributed point on polygon `i` for `uv` uniform in [0,1]^2 and `pick` uniform
/// in [0,1).
///
/// A triangle uses [`PatchGeom::point`], whose folded square is area-uniform. Its bilinear map
/// of a quad is area-uniform only on parallelograms, so a quad is sampled as its two triangles,
/// one picked in proportion to its area.
fn uniform_point(i: u32, poly: &Polygon, uv: Vec2, pick: f32) -> Vec3 {
    if poly.is_triangle() {
        return PatchGeom::root(i, poly).point(uv);
    }
    let [a, b, c, d] = poly.vertices;
    let (a1, a2) = quad_halves(poly);
    let (p, q) = if pick * (a1 + a2) < a1 { (b, c) } else { (c, d) };
    let (mut u, mut v) = (uv.x, uv.y);
    if u + v > 1.0 {
        u = 1.0 - u;
        v = 1.0 - v;
    }
    a + (p - a) * u + (q - a) * v
}

/// The paper's BRDF at one surface point, in double precision: near-mirror lobes
/// (α up to 10^6) put all their weight within 10^-3 rad of the mirror direction, where single
/// precision cannot resolve `cos^α θm`.
struct Bsdf {
    diffuse: Rgb,
    specular: Rgb,
    exponent: f64,
    /// Cosine of the horizon bound of `sh`, clamped at 0 as [`crate::brdf::glossy_lobe`] does.
    cos_bound: f64,
    /// Probability of sampling the glossy lobe rather than the cosine lobe.
    p_glossy: f64,
}

impl Bsdf {
    /// `None` for a material that reflects nothing.
    #[cfg(test)]
    fn new(m: &Material) -> Option<Bsdf> {
        Bsdf::with_diffuse(m, m.diffuse)
    }

    /// As [`Bsdf::new`] with the diffuse reflectance `diffuse` (a texel's) for the material's.
    fn with_diffuse(m: &Material, diffuse: Rgb) -> Option<Bsdf> {
        let clean = |c: Rgb| {
            let f = |v: f32| if v.is_finite() { v.max(0.0) } else { 0.0 };
            Rgb::new(f(c.r), f(c.g), f(c.b))
        };
        let diffuse = clean(diffuse);
        let specular = clean(m.specular);
        let (kd, ks) = (f64::from(diffuse.max_channel()), f64::from(specular.max_channel()));
        // Both are finite and non-negative after cleaning.
        if kd + ks <= 0.0 {
            return None;
        }
        let exponent = if m.exponent.is_finite() { f64::from(m.exponent.max(0.0)) } else { 0.0 };
        Some(Bsdf {
            diffuse,
            specular,
            exponent,
            cos_bound: f64::from(m.theta_bound.cos().max(0.0)),
            p_glossy: ks / (kd + ks),
        })
    }

    /// `fr(wo, wi)` and the solid-angle pdf with which [`Bsdf::sample`] draws `wi`.
    fn eval(&self, n: DVec3, wo: DVec3, wi: DVec3) -> (Rgb, f64) {
        let (ci, cr) = (n.dot(wi), n.dot(wo));
        if ci <= 0.0 || cr <= 0.0 {
            return (Rgb::BLACK, 0.0);
        }
        let mut f = self.diffuse * (1.0 / PI) as f32;
        let mut pdf = (1.0 - self.p_glossy) * ci / PI;
        if self.p_glossy > 0.0 {
            let h = (wo + wi).normalize_or_zero();
            let (cm, oh) = (n.dot(h), wo.dot(h));
            if cm > 0.0 && oh > 0.0 {
                let d = cos_pow(n.cross(h).length_squared(), self.exponent);
                if ci > self.cos_bound && cr > self.cos_bound {
                    let fg = (self.exponent + 2.0) / (8.0 * PI) * d / (ci * cr);
                    f += self.specular * fg as f32;
                }
                pdf += self.p_glossy * (self.exponent + 1.0) / (2.0 * PI) * d / (4.0 * oh);
            }
        }
        (f, pdf)
    }

    /// A direction drawn from the mixture of the cosine lobe and the Blinn half-vector lobe
    /// reflected about `wo`; `None` when the draw falls below the surface.
    fn sample(&self, n: DVec3, wo: DVec3, rng: &mut Rng) -> Option<DVec3> {
        let (t, b) = orthonormal_basis(n);
        let choose = f64::from(rng.next_f32());
        // 1 - u lies in (0, 1]: the logarithm below stays finite.
        let u1 = 1.0 - f64::from(rng.next_f32());
        let phi = 2.0 * PI * f64::from(rng.next_f32());
        let wi = if choose < self.p_glossy {
            // cos θm = u^(1/(α+1)); sin² through expm1 so that α = 10^6 keeps its digits.
            let sin2 = (-(2.0 * u1.ln() / (self.exponent + 1.0)).exp_m1()).clamp(0.0, 1.0);
            let (s, c) = (sin2.sqrt(), (1.0 - sin2).sqrt());
            let m = t * (s * phi.cos()) + b * (s * phi.sin()) + n * c;
            let om = wo.dot(m);
            if om <= 0.0 {
                return None;
            }
            2.0 * om * m - wo
        } else {
            let r = (1.0 - u1).sqrt();
            t * (r * phi.cos()) + b * (r * phi.sin()) + n * u1.sqrt()
        };
        (n.dot(wi) > 0.0).then_some(wi)
    }
}

/// `cos^α θ` from `sin² θ`, exact where `cos θ` rounds to 1.
fn cos_pow(sin2: f64, exponent: f64) -> f64 {
    if exponent <= 0.0 {
        return 1.0;
    }
    (0.5 * exponent * (-sin2.min(1.0)).ln_1p()).exp()
}

/// Two unit tangents completing unit `n` to a right-handed frame (Duff et al. 2017).
fn orthonormal_basis(n: DVec3) -> (DVec3, DVec3) {
    let sign = 1.0f64.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    (DVec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x), DVec3::new(b, sign + n.y * n.y * a, -n.y))
}

#[cfg(test)]
mod tests;
