//! One pixel's terms: its jittered eye samples, more of them where the pixel straddles an edge
//! or a penumbra, and what each sample and each element the samples see add to the pixel.

use glam::{DVec2, Vec3};
use rayon::prelude::*;

use super::coverage::{cover_weights, CoverWeights, Footprints, PixelCover};
use super::element_samples::{ElementSamples, EmitterSum, LinkSum};
use super::eye::View;
use super::glossy_point::{glossy_terms, GlossySamples};
use super::lights::{light_terms, sky_terms};
use super::shadows::PixelShadows;
use super::surface::{element_at, surface_point, trace_eye_ray, Shading, SurfacePoint};
use super::terms::{pixel_detail_links, pixel_emitters, share_glossy_variation, Term, TermKind};
use crate::geometry::form_factor::form_factor_point_patch;
use crate::geometry::{PatchGeom, Tracer};
use crate::rgb::Rgb;
use crate::sampling::{hash_words, Rng};
use crate::scene::{Camera, Scene};
use crate::solver::emitters::Tally;
use crate::solver::{Hierarchy, SolverParams};

/// Eye samples per side, at most, in pixels that straddle an edge between surfaces (four times
/// the preset's own: `draft`'s one a pixel gets 4x4): more cost image time for no less error,
/// fewer let rounding move edge samples enough that a scaled scene no longer renders the same.
const EDGE_SPP_SIDE: u32 = 6;

/// Shadow rays per pixel, about, toward a source whose first rays in the pixel disagree (the
/// pixel is in its penumbra): `normal`'s one ray per eye sample leaves four a pixel, whose
/// coverage of a half-lit pixel swings by a quarter with the seed.
const PENUMBRA_RAYS: u32 = 64;

/// Eye samples per side in pixels that straddle the edge of an emitter: the contrast there is
/// that of the lamp against the room (a hundred to one in the Cornell box). A uniform emitter's
/// coverage is exact (`coverage`); these samples say how much of it is hidden and what the rest
/// of the pixel sees, and are the coverage itself for an emitter with an emissive texture.
const EMITTER_EDGE_SPP_SIDE: u32 = 10;

/// Eye rays a side that measure, on a pixel straddling a silhouette between surfaces none of
/// which emits, the share of the pixel each surface covers (its shaded samples are re-weighed
/// to it): cheap against shading, which takes shadow rays and form factors at every sample.
const DENSE_SIDE: u32 = 16;

/// What a pixel's neighbourhood says about edges, from one ray through each pixel's centre: a
/// pixel whose own samples all meet one surface may still hold a sliver of another.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct EdgeHint {
    /// The centres of the pixel and its eight neighbours meet different surfaces.
    differ: bool,
    /// One of those surfaces emits.
    emitter: bool,
    /// The pixel's corners meet one polygon but different elements of it.
    elements: bool,
}

/// The surface through each pixel's centre (`u32::MAX` for none) and the element at each
/// pixel corner, and from them each pixel's [`EdgeHint`].
pub(super) fn edge_hints(
    scene: &Scene,
    tracer: &Tracer,
    h: &Hierarchy,
    cam: &Camera,
    (width, height): (u32, u32),
) -> Vec<EdgeHint> {
    let aspect = width as f32 / height as f32;
    let corner: Vec<u32> = (0..(width + 1) * (height + 1))
        .into_par_iter()
        .with_min_len(256)
        .map(|i| {
            let (x, y) = (i % (width + 1), i / (width + 1));
            let (sx, sy) = (x as f32 / width as f32, y as f32 / height as f32);
            surface_point(scene, tracer, cam.position, cam.ray_direction(sx, sy, aspect))
                .map_or(u32::MAX, |sp| element_at(scene, h, &sp))
        })
        .collect();
    let polygon = |e: u32| if e == u32::MAX { u32::MAX } else { h.patches[e as usize].geom.key.input };
    let centre: Vec<u32> = (0..width * height)
        .into_par_iter()
        .with_min_len(256)
        .map(|i| {
            let (x, y) = (i % width, i / width);
            let sx = (x as f32 + 0.5) / width as f32;
            let sy = (y as f32 + 0.5) / height as f32;
            surface_point(scene, tracer, cam.position, cam.ray_direction(sx, sy, aspect))
                .map_or(u32::MAX, |sp| sp.input)
        })
        .collect();
    let emits = |id: u32| id != u32::MAX && !scene.polygons[id as usize].emission.is_black();
    (0..width * height)
        .map(|i| {
            let (x, y) = (i % width, i / width);
            let own = centre[i as usize];
            let mut hint = EdgeHint::default();
            for ny in y.saturating_sub(1)..=(y + 1).min(height - 1) {
                for nx in x.saturating_sub(1)..=(x + 1).min(width - 1) {
                    let other = centre[(ny * width + nx) as usize];
                    if other != own {
                        hint.differ = true;
                        hint.emitter |= emits(other) || emits(own);
                    }
                }
            }
            let at = |dx: u32, dy: u32| corner[((y + dy) * (width + 1) + x + dx) as usize];
            let cs = [at(0, 0), at(1, 0), at(0, 1), at(1, 1)];
            hint.elements =
                cs.iter().all(|&c| polygon(c) == polygon(cs[0])) && cs.iter().any(|&c| c != cs[0]);
            hint
        })
        .collect()
}

/// What every pass over one pixel's samples reads: the solved scene, the view, the image's size,
/// the pixel and the emitter footprints that cross it.
pub(super) struct Pixel<'a> {
    shading: Shading<'a>,
    view: &'a View,
    size: (u32, u32),
    at: (u32, u32),
    params: &'a SolverParams,
    covers: Vec<PixelCover<'a>>,
}

/// The sampling rates of one pass over a pixel.
#[derive(Clone, Copy, Debug)]
struct Rates {
    /// Eye samples per side.
    side: u32,
    /// Shadow rays per side per eye sample.
    shadow_side: u32,
    /// Final gather rays per side per eye sample: about the preset's count over the pixel.
    gather_side: u32,
    /// Shadow rays per side per eye sample toward a source whose first rays in the pixel
    /// disagree.
    penumbra_side: u32,
}

/// What a pass's eye samples met: for each, the surface it sees, the element under it and the
/// texel there over the polygon's transport reflectance; or the direction of a ray that leaves
/// the scene.
struct EyeSamples {
    hits: Vec<Option<(SurfacePoint, u32, Rgb)>>,
    escaped: Vec<Option<Vec3>>,
    /// Each sample's position in pixel coordinates (exact passes only).
    positions: Vec<DVec2>,
}

impl EyeSamples {
    /// The polygon each sample sees.
    fn polygons(&self) -> Vec<Option<u32>> {
        self.hits.iter().map(|h| h.as_ref().map(|(sp, _, _)| sp.input)).collect()
    }

    /// True when the samples see more than one surface (or some see none).
    fn mixed(&self) -> bool {
        let first = self.hits[0].as_ref().map(|(sp, _, _)| sp.input);
        self.hits.iter().any(|hit| hit.as_ref().map(|(sp, _, _)| sp.input) != first)
    }

    /// True when some sample sees an emitter.
    fn emits(&self, scene: &Scene) -> bool {
        self.hits.iter().flatten().any(|(sp, _, _)| !scene.polygons[sp.input as usize].emission.is_black())
    }
}

/// Multiply the terms from `start` by the share of the pixel `polygon` covers, when it is known.
fn cover(weights: Option<&CoverWeights>, terms: &mut [Term], start: usize, polygon: Option<u32>) {
    if let Some(w) = weights {
        let f = w.factor(polygon);
        for t in &mut terms[start..] {
            t.w *= f;
        }
    }
}

impl<'a> Pixel<'a> {
    /// Pixel `at` of an image of `size` of `view`.
    pub(super) fn new(
        shading: Shading<'a>,
        view: &'a View,
        (size, at): ((u32, u32), (u32, u32)),
        params: &'a SolverParams,
        footprints: &'a Footprints,
    ) -> Pixel<'a> {
        Pixel { shading, view, size, at, params, covers: footprints.in_pixel(at) }
    }

    /// The pixel's terms, weights already divided by the sample count: `spp_side²`
    /// jittered samples, box filtered; `(4 spp_side)²`, at most `EDGE_SPP_SIDE²`, where the pixel's
    /// samples or its neighbours' centres meet different surfaces (each surface's samples weighed
    /// by the share of `DENSE_SIDE²` eye rays that meet it), `EMITTER_EDGE_SPP_SIDE²` (one
    /// shadow ray a sample) where one of those surfaces emits, and `(spp_side + 1)²` where its
    /// corners meet one surface but different elements of it.
    pub(super) fn terms(&self, hint: EdgeHint, terms: &mut Vec<Term>) {
        let params = self.params;
        let (x, y) = self.at;
        let mut rng =
            Rng::new(hash_words(&[params.seed, crate::sampling::salt::PIXEL, u64::from(x), u64::from(y)]));
        let side = params.spp_side.max(1);
        let shadow_side = params.shadow_side.max(1);
        // Where an emitter's footprint has an edge inside the pixel, its coverage is known exactly.
        let emitter_edge = self.covers.iter().any(|c| c.area < 1.0 - 1e-9);
        // A pixel straddling elements of one polygon, whose radiances step between them, takes one
        // more sample a side: its few samples would weigh the two sides by how many fall on each,
        // which swings with the seed more than anything else in a Lambertian room's image.
        let first = if hint.elements && !hint.differ && !emitter_edge { side + 1 } else { side };
        let (mixed, emits) = self.pass((first, shadow_side), false, false, &mut rng, terms);
        if mixed || hint.differ || emitter_edge {
            // The pixel straddles an edge between surfaces (or a silhouette): its value is a
            // coverage fraction, which a few samples estimate poorly.
            let emitter = (mixed && emits) || hint.emitter || emitter_edge;
            let (edge_side, edge_shadow_side) = if emitter {
                (EMITTER_EDGE_SPP_SIDE, 1)
            } else {
                ((4 * side).min(EDGE_SPP_SIDE), shadow_side)
            };
            if edge_side > first || emitter {
                self.pass((edge_side.max(first), edge_shadow_side), emitter, !emitter, &mut rng, terms);
            }
        }
    }

    /// One pass of `side²` eye samples with `shadow_side²` shadow rays each into `terms` (cleared
    /// first): `exact` weighs the surfaces by the emitters' exact coverage, `dense` by a dense
    /// grid of eye rays where the samples see more than one. Whether they did, and whether one
    /// saw an emitter.
    fn pass(
        &self,
        (side, shadow_side): (u32, u32),
        exact: bool,
        dense: bool,
        rng: &mut Rng,
        terms: &mut Vec<Term>,
    ) -> (bool, bool) {
        let Shading { scene, h, .. } = self.shading;
        let params = self.params;
        terms.clear();
        let n = side * side;
        let base_side = params.spp_side.max(1);
        let gather_side = (params.final_gather * base_side + side / 2) / side.max(1);
        let gather_side = if params.final_gather > 0 { gather_side.max(1) } else { 0 };
        let penumbra_side = ((PENUMBRA_RAYS as f32 / n as f32).sqrt().round() as u32).max(1);
        let rates = Rates { side, shadow_side, gather_side, penumbra_side };
        // Which stratum of a source each sample's shadow rays take, shuffled: in sample order the
        // samples on one side of an edge through the pixel would all look at one side of the
        // source (a floor at a box's foot saw only the lamp's hidden half).
        let mut order: Vec<u32> = (0..n).collect();
        rng.shuffle(&mut order);
        let samples = self.eye_samples(side, exact, rng);
        let (mixed, emits) = (samples.mixed(), samples.emits(scene));
        let weights = self.cover_weights(&samples, exact, dense && mixed, rng);
        let weights = weights.as_ref();
        let mut groups = self.element_groups(&samples, gather_side);
        let mut glossy: Vec<GlossySamples> = Vec::new();
        for (s, hit) in samples.hits.iter().enumerate() {
            let start = terms.len();
            match hit {
                Some(hit) => self.sample_terms(
                    (s as u32, hit),
                    (&mut groups, &mut glossy),
                    (rng, &order, rates),
                    terms,
                ),
                None => {
                    if let Some(dir) = samples.escaped[s] {
                        sky_terms(scene, dir, terms);
                    }
                }
            }
            cover(weights, terms, start, hit.as_ref().map(|(sp, _, _)| sp.input));
        }
        let eye = self.view.camera.position;
        for g in &glossy {
            let start = terms.len();
            let mut shadows = PixelShadows { rng, order: &order, spp_side: side, ray_side: shadow_side };
            glossy_terms(self.shading, self.view, eye, g, &mut shadows, params.detail_share, terms);
            cover(weights, terms, start, Some(g.input()));
        }
        for g in &groups {
            let start = terms.len();
            self.element_group_terms(g, (rng, &order, rates), terms);
            cover(weights, terms, start, Some(h.patches[g.element as usize].geom.key.input));
        }
        if let Some(w) = weights {
            for (e, c) in w.unseen() {
                terms.push(Term {
                    src: e,
                    node: u32::MAX,
                    kind: TermKind::Emission,
                    w: Rgb::splat(c * n as f32),
                });
            }
        }
        for t in terms.iter_mut() {
            t.w = t.w / n as f32;
        }
        (mixed, emits)
    }

    /// The eye ray through pixel coordinates `(fx, fy)` of this pixel's image.
    fn eye_ray(&self, (px, py): (f32, f32)) -> Vec3 {
        let (width, height) = self.size;
        self.view.camera.ray_direction(px / width as f32, py / height as f32, width as f32 / height as f32)
    }

    /// `side²` jittered eye samples over the pixel, and what each meets.
    fn eye_samples(&self, side: u32, exact: bool, rng: &mut Rng) -> EyeSamples {
        let Shading { scene, tracer, h } = self.shading;
        let (x, y) = self.at;
        let n = side * side;
        let mut positions: Vec<DVec2> = Vec::with_capacity(if exact { n as usize } else { 0 });
        let mut hits = Vec::with_capacity(n as usize);
        let mut escaped = Vec::with_capacity(n as usize);
        for s in 0..n {
            let fx = ((s % side) as f32 + rng.next_f32()) / side as f32;
            let fy = ((s / side) as f32 + rng.next_f32()) / side as f32;
            if exact {
                positions.push(DVec2::new(f64::from(x) + f64::from(fx), f64::from(y) + f64::from(fy)));
            }
            let dir = self.eye_ray((x as f32 + fx, y as f32 + fy));
            let (seen, left) = trace_eye_ray(scene, tracer, self.view.camera.position, dir);
            escaped.push(left.then_some(dir));
            hits.push(seen.map(|sp| {
                let p = element_at(scene, h, &sp);
                let texture = scene.diffuse_at(&scene.polygons[sp.input as usize], sp.uv).1;
                (sp, p, texture)
            }));
        }
        EyeSamples { hits, escaped, positions }
    }

    /// The polygon the eye ray through pixel coordinates `p` meets.
    fn polygon_at(&self, p: DVec2) -> Option<u32> {
        let (width, height) = self.size;
        let cam = &self.view.camera;
        let dir = cam.ray_direction(
            (p.x / f64::from(width)) as f32,
            (p.y / f64::from(height)) as f32,
            width as f32 / height as f32,
        );
        surface_point(self.shading.scene, self.shading.tracer, cam.position, dir).map(|sp| sp.input)
    }

    /// The share of the pixel each surface its samples see covers, where it is measured: by a
    /// dense grid of eye rays (`dense`), or by the emitters' exact footprints (`exact`).
    fn cover_weights(
        &self,
        samples: &EyeSamples,
        exact: bool,
        dense: bool,
        rng: &mut Rng,
    ) -> Option<CoverWeights> {
        let (x, y) = self.at;
        if dense {
            let side = f64::from(DENSE_SIDE);
            let met: Vec<Option<u32>> = (0..DENSE_SIDE * DENSE_SIDE)
                .map(|s| {
                    let fx = (f64::from(s % DENSE_SIDE) + f64::from(rng.next_f32())) / side;
                    let fy = (f64::from(s / DENSE_SIDE) + f64::from(rng.next_f32())) / side;
                    self.polygon_at(DVec2::new(f64::from(x) + fx, f64::from(y) + fy))
                })
                .collect();
            Some(CoverWeights::from_dense(&samples.polygons(), &met))
        } else if exact && !self.covers.is_empty() {
            Some(cover_weights(&self.covers, &samples.polygons(), &samples.positions, rng, |p| {
                self.polygon_at(p)
            }))
        } else {
            None
        }
    }

    /// The samples on each element with diffuse reflectance, with the element's detail links
    /// and sampled emitters. The samples on one element share its links' point form factors,
    /// taken once at their centroid (the form factor varies across a pixel's footprint by far
    /// less than across the element); shadow rays stay per sample, stratified over the pixel.
    fn element_groups(&self, samples: &EyeSamples, gather_side: u32) -> Vec<ElementSamples> {
        let Shading { tracer, h, .. } = self.shading;
        let params = self.params;
        let mut groups: Vec<ElementSamples> = Vec::new();
        for (sp, p, texture) in samples.hits.iter().flatten() {
            if h.rho_d[sp.input as usize].max_channel() <= 0.0 {
                continue;
            }
            match groups.iter_mut().find(|g| g.element == *p) {
                Some(g) => {
                    g.count += 1;
                    g.sum += sp.point;
                    g.shading += sp.shading;
                    g.texture += *texture;
                }
                None => groups.push(ElementSamples {
                    element: *p,
                    count: 1,
                    sum: sp.point,
                    shading: sp.shading,
                    gathered: gather_side > 0 && h.clustered.get(sp.input as usize).copied().unwrap_or(false),
                    texture: *texture,
                    links: Vec::new(),
                    emitters: Vec::new(),
                    points: Vec::new(),
                }),
            }
        }
        let eps = tracer.epsilon();
        for g in &mut groups {
            let normal = h.patches[g.element as usize].geom.normal;
            let centroid = g.sum / g.count as f32 + normal * eps;
            for k in pixel_detail_links(h, g.element, params.detail_share).filter(|_| !g.gathered) {
                let l = &h.detail_links[k];
                let f = form_factor_point_patch(centroid, normal, &h.patches[l.src as usize].geom);
                g.links.push(LinkSum::new(k as u32, f));
            }
            // The emitters' direct light follows the shading normal, as a path tracer's
            // next-event estimate does (the cosine about it, directions below the geometric
            // surface left out by the shadow rays).
            let shading = g.shading.normalize_or(normal);
            for (k, d) in pixel_emitters(h, g.element, params.detail_share) {
                let ff = form_factor_point_patch(centroid, shading, &h.direct.emitter_geoms[k]);
                let (mean, partly) = d.map_or((0.0, false), |d| (d.g, d.partly));
                g.emitters.push(EmitterSum { emitter: k as u32, ff, mean, partly, tally: Tally::default() });
            }
        }
        groups
    }

    /// The terms of sample `s` at `hit`: the punctual lights and emission at its point, the
    /// element's radiance (or its final gather), its shadow rays into its element's sums, its
    /// glossy reflector into `glossy`.
    fn sample_terms(
        &self,
        (s, (sp, p, tex)): (u32, &(SurfacePoint, u32, Rgb)),
        (groups, glossy): (&mut [ElementSamples], &mut Vec<GlossySamples>),
        (rng, order, rates): (&mut Rng, &[u32], Rates),
        terms: &mut Vec<Term>,
    ) {
        let Shading { scene, tracer, h } = self.shading;
        let params = self.params;
        let Rates { side, shadow_side, gather_side, penumbra_side } = rates;
        let tex = *tex;
        let mut shadows = PixelShadows { rng, order, spp_side: side, ray_side: shadow_side };
        let mut shadow = shadows.sampler(s);
        let xs = sp.point + sp.normal * tracer.epsilon();
        let group = groups.iter().position(|g| g.element == *p);
        // A gathered sample takes every light at its own point, not the element's mean.
        let counted = group.is_some_and(|g| !groups[g].gathered);
        light_terms(self.shading, sp, (*p, counted), tex, self.view.camera.position, shadow.rng, terms);
        let sides = (order, side, shadow_side, penumbra_side);
        match group.map(|g| &mut groups[g]) {
            Some(g) if g.gathered => {
                let rho = h.rho_d[sp.input as usize] * tex;
                let gather = (gather_side, params.gather_bounces);
                self.shading.gather_terms((sp, xs, *p), rho, gather, shadow.rng, terms);
                if !scene.polygons[sp.input as usize].emission.is_black() {
                    terms.push(Term::emission(sp.input, Rgb::splat(1.0)));
                }
                g.add_sample(tracer, h, (s, xs, sp), sides, shadow.rng);
            }
            Some(g) => {
                // The element's radiance includes its emission (and a textured polygon
                // does not emit, so the texel over the element's own mean scales all of it).
                terms.push(Term::radiance(*p, u32::MAX, tex.ratio(h.tint(*p)[0])));
                for sum in &mut g.links {
                    let l = &h.detail_links[sum.link as usize];
                    let v = if l.vis < 1.0 && sum.ff > 0.0 {
                        shadow.visible_fraction(tracer, xs, sp.normal, &h.patches[l.src as usize].geom)
                    } else {
                        1.0
                    };
                    sum.add(v);
                }
                g.add_sample(tracer, h, (s, xs, sp), sides, shadow.rng);
            }
            None => terms.push(Term {
                src: sp.input,
                node: u32::MAX,
                kind: TermKind::Emission,
                w: Rgb::splat(1.0),
            }),
        }
        let poly = &scene.polygons[sp.input as usize];
        if scene.material_of(poly).emissive_texture.is_some() && !poly.emission.is_black() {
            // The emissive texel against the emission already counted: the element's
            // (in its radiance) or, without reflectance, the polygon's.
            let counted = if counted { h.tint(*p)[1] } else { Rgb::splat(1.0) };
            let w = scene.emission_ratio(poly, sp.uv) - counted;
            terms.push(Term { src: sp.input, node: u32::MAX, kind: TermKind::Emission, w });
        }
        GlossySamples::add(glossy, scene, self.view, sp, s, xs);
    }

    /// The terms of the samples on one element: each detail link's and each sampled emitter's
    /// light as the samples' shadow rays saw it, against what the element's radiance holds of it.
    fn element_group_terms(
        &self,
        g: &ElementSamples,
        (rng, order, rates): (&mut Rng, &[u32], Rates),
        terms: &mut Vec<Term>,
    ) {
        let Shading { scene, tracer, h } = self.shading;
        let Rates { side, shadow_side, penumbra_side, .. } = rates;
        let rho_d =
            h.rho_d[h.patches[g.element as usize].geom.key.input as usize] * (g.texture / g.count as f32);
        // The pixel is in a source's penumbra where its few rays disagree: the visible part
        // is estimated again with more of them.
        let mut penumbra = |sum: &LinkSum, src: &PatchGeom, emits: bool| {
            if sum.lit && sum.shadowed && emits && penumbra_side > shadow_side {
                let mut shadows =
                    PixelShadows { rng: &mut *rng, order, spp_side: side, ray_side: penumbra_side };
                g.points
                    .iter()
                    .map(|&(s, xs, normal)| {
                        sum.ff * shadows.sampler(s).visible_fraction(tracer, xs, normal, src)
                    })
                    .sum()
            } else {
                sum.seen
            }
        };
        let mut seen: Vec<f32> = g
            .links
            .iter()
            .map(|sum| {
                let src = &h.patches[h.detail_links[sum.link as usize].src as usize].geom;
                penumbra(sum, src, !scene.polygons[src.key.input as usize].emission.is_black())
            })
            .collect();
        let count = g.count as f32;
        share_glossy_variation(h, |k| &h.detail_links[g.links[k].link as usize], &mut seen, count);
        for (sum, fv) in g.links.iter().zip(seen) {
            let l = &h.detail_links[sum.link as usize];
            let w = rho_d * (fv - count * l.ff);
            terms.push(Term::linked(l.src, l.src_node, w));
        }
        let shading = g.shading.normalize_or(h.patches[g.element as usize].geom.normal);
        for sum in &g.emitters {
            let e = &h.direct.emitter_geoms[sum.emitter as usize];
            let mut tally = sum.tally;
            if !sum.partly && tally.lit() && tally.shadowed() && penumbra_side > shadow_side {
                // The element's points all saw the emitter alike, but this pixel's rays
                // disagree: it is on a shadow's edge after all.
                let mut shadows =
                    PixelShadows { rng: &mut *rng, order, spp_side: side, ray_side: penumbra_side };
                for &(s, xs, normal) in &g.points {
                    let t = shadows.sampler(s).tally(tracer, xs, (normal, shading), e);
                    tally.weight += t.weight;
                    tally.seen += t.seen;
                }
            }
            let fv = count * sum.ff * tally.fraction();
            // A gathered element's radiance is not in the pixel: the emitter counts whole.
            let mean = if g.gathered { 0.0 } else { sum.mean };
            let w = rho_d * (fv - count * mean * std::f32::consts::FRAC_1_PI);
            terms.push(Term::emission(h.direct.emitters[sum.emitter as usize], w));
        }
    }
}
