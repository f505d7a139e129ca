//! Direct light from the lights that are not surfaces (punctual lights and the sky, see
//! [`crate::scene::light`]). A point has no area to refine against, so its light is not linked:
//! each element gets the mean irradiance each light gives it (shadow rays from stratified
//! points), each glossy interaction the light each light reflects toward its receiver, and the
//! view evaluates both again at every pixel sample. What they reflect then travels through the
//! links and triples like any other radiance.
//!
//! Sampled emitters (see [`super::emitters`]) are lights here too, after the scene's own:
//! light `scene.lights.len() + k` is emitting polygon `emitters[k]`, its colour that polygon's
//! emission. Their glossy reflection is not kept here but travels through the triples.
//!
//! Every value is kept per unit of its light's colour, so a re-light only re-weighs.

use std::f32::consts::PI;

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use super::emitters::{faces, point_light, rays_side, sampled_emitters};
pub use super::hierarchy::{DirectGlossy, DirectIrradiance, DirectLight};
use super::hierarchy::{Hierarchy, Target};
use crate::brdf::glossy_lobe;
use crate::geometry::light_query::{light_at, punctual_irradiance, SkyRays};
use crate::geometry::{PatchGeom, Tracer};
use crate::rgb::Rgb;
use crate::sampling::{hash_words, Rng};
use crate::scene::{LightShape, Material, Scene};

/// Points per side of the stratified grid over an element for point and directional lights:
/// at least this many, more on elements larger than Aeps (a spot's edge or a shadow across a
/// large element is otherwise a coarse guess), at most [`MAX_POINT_SIDE`].
const POINT_SIDE: u32 = 2;
const MAX_POINT_SIDE: u32 = 12;
/// Points per side over an element for the sky, and directions per side per point.
const SKY_POINT_SIDE: u32 = 2;
const SKY_DIRECTION_SIDE: u32 = 4;
/// Directions per side for an input polygon's estimate in the radiance weights.
const WEIGHT_SKY_SIDE: u32 = 2;
/// Shadow rays per side toward each sampled emitter for that estimate.
const WEIGHT_EMITTER_SIDE: u32 = 2;

/// Points per side for an element of area `area` when Aeps is `aeps_abs`.
fn point_side(area: f32, aeps_abs: f32) -> u32 {
    let side = (area / aeps_abs.max(f32::MIN_POSITIVE)).sqrt().ceil();
    if side.is_finite() {
        (side as u32).clamp(POINT_SIDE, MAX_POINT_SIDE)
    } else {
        MAX_POINT_SIDE
    }
}

/// Stratified points of a patch, jittered by `rng`.
fn patch_points(g: &PatchGeom, side: u32, rng: &mut Rng) -> Vec<Vec3> {
    let mut out = Vec::with_capacity((side * side) as usize);
    for i in 0..side {
        for j in 0..side {
            let uv = Vec2::new(
                (i as f32 + rng.next_f32()) / side as f32,
                (j as f32 + rng.next_f32()) / side as f32,
            );
            out.push(g.point(uv));
        }
    }
    out
}

/// The mean irradiance every light gives patch `g`, per unit of its colour.
fn patch_irradiance(
    scene: &Scene,
    tracer: &Tracer,
    g: &PatchGeom,
    side: u32,
    seed: u64,
) -> (Vec<DirectIrradiance>, bool) {
    let mut rng = Rng::new(hash_words(&[
        seed,
        crate::sampling::salt::PATCH_LIGHTS,
        g.key.words()[0],
        g.key.words()[1],
    ]));
    let mut out = Vec::new();
    let points = patch_points(g, side, &mut rng);
    let sky: Vec<SkyRays> = if scene.lights.iter().any(|l| l.shape.is_sky()) {
        patch_points(g, SKY_POINT_SIDE, &mut rng)
            .into_iter()
            .map(|x| SkyRays::cast(tracer, x, g.normal, SKY_DIRECTION_SIDE, &mut rng))
            .collect()
    } else {
        Vec::new()
    };
    // Some of the sky hidden and some seen: the view evaluates it again at each sample.
    let partly = sky.iter().any(SkyRays::any_blocked) && sky.iter().any(SkyRays::any_escaped);
    for (li, light) in scene.lights.iter().enumerate() {
        let e = if light.shape.is_sky() {
            sky.iter().map(|r| r.irradiance(&light.shape)).sum::<f32>() / sky.len() as f32
        } else {
            let sum: f32 =
                points.iter().map(|&x| punctual_irradiance(tracer, &light.shape, x, g.normal)).sum();
            sum / points.len() as f32
        };
        if e > 0.0 {
            out.push(DirectIrradiance { light: li as u32, g: e, partly: false });
        }
    }
    (out, partly)
}

/// The glossy radiance a point light sends from patch `g` of material `m` toward `target`,
/// per unit of its colour, averaged over the patch's points.
fn patch_glossy(
    tracer: &Tracer,
    light: &LightShape,
    m: &Material,
    g: &PatchGeom,
    target: Vec3,
    rng: &mut Rng,
) -> Rgb {
    let points = patch_points(g, POINT_SIDE, rng);
    let mut sum = 0.0;
    for &x in &points {
        let wr = (target - x).normalize_or_zero();
        if wr.dot(g.normal) <= 0.0 {
            continue;
        }
        if let Some((wi, e)) = light_at(tracer, light, x, g.normal, g.normal) {
            sum += e * glossy_lobe(g.normal, wi, wr, m.exponent, m.theta_bound);
        }
    }
    m.specular * (sum / points.len() as f32)
}

/// The mean irradiance each sampled emitter (`emitters`, light `first + k`) gives element `g`
/// per unit radiance, from `side`² stratified points with [`rays_side`] shadow rays each, pushed
/// onto `out`.
fn area_irradiance(
    tracer: &Tracer,
    g: &PatchGeom,
    emitters: &[PatchGeom],
    (side, seed): (u32, u64),
    first: u32,
    out: &mut Vec<DirectIrradiance>,
) {
    let eps = tracer.epsilon();
    let mut facing =
        emitters.iter().enumerate().filter(|(_, e)| e.key.input != g.key.input && faces(g, e, eps));
    if facing.clone().next().is_none() {
        return;
    }
    let [w0, w1] = g.key.words();
    let mut rng = Rng::new(hash_words(&[seed, crate::sampling::salt::AREA_IRRADIANCE, w0, w1]));
    let points: Vec<Vec3> = patch_points(g, side, &mut rng).into_iter().map(|x| x + g.normal * eps).collect();
    let rays = rays_side(side);
    // Per facing emitter, per point: the irradiance it gives, whether some ray arrived and
    // whether some was blocked.
    let mut seen: Vec<(usize, Vec<PointLight>)> = Vec::new();
    for (k, e) in facing.by_ref() {
        let values = points
            .iter()
            .map(|&x| {
                let (f, tally) = point_light(tracer, x, (g.normal, g.normal), e, rays, &mut rng);
                (f * tally.fraction(), f > 0.0 && tally.lit(), f > 0.0 && tally.shadowed())
            })
            .collect();
        seen.push((k, values));
    }
    // A point no emitter reaches may lie where back faces enclose the element (floor under a
    // box standing on it): nothing sees it and it lights nothing, so the element's mean, which
    // is what it reflects onward, is over the rest. It is enclosed when a ray from it toward an
    // emitter meets a back face first.
    let enclosed: Vec<bool> = (0..points.len())
        .map(|i| {
            let Some((k, _)) = seen.iter().find(|(_, v)| v[i].2) else { return false };
            if seen.iter().any(|(_, v)| v[i].1) {
                return false;
            }
            let d = (emitters[*k].center - points[i]).normalize_or_zero();
            tracer.intersect(points[i], d, 0.0).is_some_and(|hit| !hit.front)
        })
        .collect();
    let open = enclosed.iter().filter(|&&c| !c).count();
    for (k, values) in seen {
        let (mut sum, mut lit, mut dark) = (0.0f32, false, false);
        for (&(v, l, d), &shut) in values.iter().zip(&enclosed) {
            if shut && open > 0 {
                continue;
            }
            sum += v;
            lit |= l;
            dark |= d;
        }
        let mean = sum / (if open > 0 { open } else { points.len() }) as f32;
        if mean > 0.0 {
            out.push(DirectIrradiance { light: first + k as u32, g: mean, partly: lit && dark });
        }
    }
}

/// One emitter's irradiance at one point of an element, whether some shadow ray arrived and
/// whether some was blocked.
type PointLight = (f32, bool, bool);

impl Hierarchy {
    /// Compute the direct light of `scene`'s lights and sampled emitters on every element, and
    /// of its lights on every glossy interaction.
    pub(super) fn compute_direct(&mut self, scene: &Scene, tracer: &Tracer, seed: u64) {
        let emitters = sampled_emitters(scene);
        if scene.lights.is_empty() && emitters.is_empty() {
            self.direct = DirectLight::default();
            return;
        }
        let punctual = scene.lights.len() as u32;
        let emitter_geoms: Vec<PatchGeom> =
            emitters.iter().map(|&e| PatchGeom::root(e, &scene.polygons[e as usize])).collect();
        let per_patch: Vec<(Vec<DirectIrradiance>, bool)> = (0..self.patches.len())
            .into_par_iter()
            .map(|p| {
                let patch = &self.patches[p];
                let poly = &scene.polygons[patch.geom.key.input as usize];
                if !patch.is_leaf() || !scene.material_of(poly).reflects() {
                    return (Vec::new(), false);
                }
                let side = point_side(patch.geom.area, self.aeps_abs);
                let (mut lights, partly) = if scene.lights.is_empty() {
                    (Vec::new(), false)
                } else {
                    patch_irradiance(scene, tracer, &patch.geom, side, seed)
                };
                if !scene.diffuse_of(poly).is_black() {
                    area_irradiance(tracer, &patch.geom, &emitter_geoms, (side, seed), punctual, &mut lights);
                }
                (lights, partly)
            })
            .collect();
        let per_node: Vec<Vec<DirectGlossy>> = (0..self.nodes.len())
            .into_par_iter()
            .map(|n| {
                let node = &self.nodes[n];
                let target = match node.to {
                    _ if !node.is_leaf() => return Vec::new(),
                    Target::Patch(k) => self.patches[k as usize].geom.center,
                    Target::Cluster(c) => self.clusters.nodes[c as usize].centroid,
                    Target::Eye => return Vec::new(),
                };
                let g = &self.patches[node.from as usize].geom;
                let m = scene.material_of(&scene.polygons[g.key.input as usize]);
                let mut rng = Rng::new(hash_words(&[seed, crate::sampling::salt::GLOSSY_DIRECT, n as u64]));
                scene
                    .lights
                    .iter()
                    .enumerate()
                    .filter(|(_, l)| !l.shape.is_sky())
                    .filter_map(|(li, l)| {
                        let r = patch_glossy(tracer, &l.shape, m, g, target, &mut rng);
                        (!r.is_black()).then_some(DirectGlossy { light: li as u32, r })
                    })
                    .collect()
            })
            .collect();
        let mut colour: Vec<Rgb> = scene.lights.iter().map(|l| l.intensity).collect();
        colour.extend(emitters.iter().map(|&e| scene.polygons[e as usize].emission));
        let mut sampled = vec![false; if emitters.is_empty() { 0 } else { scene.polygons.len() }];
        for &e in &emitters {
            sampled[e as usize] = true;
        }
        let mut d = DirectLight { colour, emitters, emitter_geoms, punctual, sampled, ..Default::default() };
        d.start = Vec::with_capacity(per_patch.len() + 1);
        d.start.push(0);
        let has_sky = scene.lights.iter().any(|l| l.shape.is_sky());
        for (v, partly) in per_patch {
            d.irradiance.extend(v);
            d.start.push(d.irradiance.len() as u32);
            if has_sky {
                d.sky_partly.push(partly);
            }
        }
        d.glossy_start = Vec::with_capacity(per_node.len() + 1);
        d.glossy_start.push(0);
        for v in per_node {
            d.glossy.extend(v);
            d.glossy_start.push(d.glossy.len() as u32);
        }
        self.direct = d;
    }

    /// The direction-independent radiance element `p` reflects of the direct light.
    pub fn direct_radiance(&self, p: u32) -> Rgb {
        let e = self.direct.irradiance_of(p);
        if e.is_black() {
            return e;
        }
        e * self.rho_d[self.patches[p as usize].geom.key.input as usize] * (1.0 / PI)
    }

    /// What the sampled emitters' direct light at the point `y` (lifted off its surface,
    /// normal `n`) of element `e` of input `input` adds to the element's radiance there, against
    /// its mean over the element, per unit of each emitter's emission (index among
    /// [`DirectLight::emitters`]); one shadow ray each. The light a surface sends varies across
    /// its element with its own shadows (a fin lit at its tip and dark at its root), which the
    /// element's radiance averages away: a ray that meets it reads this too.
    pub fn direct_correction<'a>(
        &'a self,
        tracer: &'a Tracer,
        (input, e): (u32, u32),
        (y, ng, ns): (Vec3, Vec3, Vec3),
        rng: &'a mut Rng,
    ) -> impl Iterator<Item = (usize, Rgb)> + 'a {
        let d = &self.direct;
        let rho = self.rho_d[input as usize] * self.tint(e)[0] * (1.0 / PI);
        let lit = !rho.is_black();
        d.emitter_geoms.iter().enumerate().filter(move |(_, eg)| lit && eg.key.input != input).filter_map(
            move |(k, eg)| {
                let mean = d.emitters_of(e).find(|&(j, _)| j == k).map_or(0.0, |(_, s)| s.g);
                let (f, tally) = point_light(tracer, y, (ng, ns), eg, 1, rng);
                let delta = f * tally.fraction() - mean;
                (delta != 0.0).then_some((k, rho * delta))
            },
        )
    }

    /// Take `scene`'s emission and light colours (a re-light of the scene that was solved);
    /// gather again afterwards.
    pub fn set_emission(&mut self, scene: &Scene) {
        self.emission = scene.polygons.iter().map(|p| p.emission).collect();
        let mut colour: Vec<Rgb> = scene.lights.iter().map(|l| l.intensity).collect();
        colour.extend(self.direct.emitters.iter().map(|&e| self.emission[e as usize]));
        self.direct.colour = colour;
    }
}

/// The direct light each input polygon reflects, per channel, with every light at the
/// strength refinement weighs it by (see `solver::unit_emission`): what the radiance weights
/// count as the polygon's own light, from the scene's lights and (second) from its sampled
/// emitters. One point per input (its centroid), a shadow ray per punctual light, a few sky
/// rays and a few shadow rays per sampled emitter: an estimate.
pub fn input_direct(scene: &Scene, tracer: &Tracer) -> Vec<(Rgb, Rgb)> {
    let emitters: Vec<PatchGeom> =
        sampled_emitters(scene).iter().map(|&e| PatchGeom::root(e, &scene.polygons[e as usize])).collect();
    if scene.lights.is_empty() && emitters.is_empty() {
        return vec![(Rgb::BLACK, Rgb::BLACK); scene.polygons.len()];
    }
    scene
        .polygons
        .par_iter()
        .enumerate()
        .map(|(i, p)| {
            let m = scene.material_of(p);
            let x = p.centroid();
            let mut rng = Rng::new(hash_words(&[crate::sampling::salt::INPUT_DIRECT, i as u64]));
            let mut e = Rgb::BLACK;
            let mut sky: Option<SkyRays> = None;
            for l in scene.lights.iter().filter(|l| !l.intensity.is_black()) {
                let g = if l.shape.is_sky() {
                    sky.get_or_insert_with(|| SkyRays::cast(tracer, x, p.normal, WEIGHT_SKY_SIDE, &mut rng))
                        .irradiance(&l.shape)
                } else {
                    punctual_irradiance(tracer, &l.shape, x, p.normal)
                };
                e += l.intensity * g;
            }
            let g = PatchGeom::root(i as u32, p);
            let x = x + p.normal * tracer.epsilon();
            let mut from_emitters = Rgb::BLACK;
            for em in emitters.iter().filter(|em| em.key.input != i as u32 && faces(&g, em, tracer.epsilon()))
            {
                let (f, tally) =
                    point_light(tracer, x, (p.normal, p.normal), em, WEIGHT_EMITTER_SIDE, &mut rng);
                from_emitters += scene.polygons[em.key.input as usize].emission * (f * tally.fraction());
            }
            let rho = (scene.diffuse_of(p) + m.specular) * (1.0 / PI);
            (e * rho, from_emitters * rho)
        })
        .collect()
}
