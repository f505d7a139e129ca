//! A pixel as terms: weights on radiances of the solved hierarchy, linear in the solution so a
//! computed view re-lights by re-weighing; and the terms of an element's radiance at a point,
//! its links and sampled emitters re-evaluated there where they vary across the element.

use glam::Vec3;

use super::shadows::ShadowSampler;
use super::surface::Shading;
use crate::geometry::form_factor::form_factor_point_patch;
use crate::rgb::Rgb;
use crate::solver::direct::DirectIrradiance;
use crate::solver::emitters::faces;
use crate::solver::{DLink, Hierarchy};

/// What a term weighs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum TermKind {
    /// The radiance of patch `src` toward a reflector (its glossy interaction `node`, or
    /// `u32::MAX`).
    Radiance,
    /// The emission of input polygon `src`.
    Emission,
    /// The intensity of cluster source `src` of the view (an index into its cluster sources).
    Cluster,
    /// The colour of light `src` of the scene (a punctual light or a part of the sky).
    Light,
    /// The radiance of patch `src` toward a Lambertian receiver (its glossy interaction `node`,
    /// or `u32::MAX`): as `Radiance` but without a sampled emitter's emission.
    Linked,
    /// The indirect light patch `src` reflects: its radiance without its emission and the
    /// direct light of the sampled emitters, punctual lights and sky.
    Indirect,
}

/// One term of a pixel: a weight on one radiance of the solved hierarchy. A pixel is a sum of
/// terms, linear in the solution, so a view computed once can be re-lit by re-weighing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Term {
    /// A patch index, an input polygon index or a cluster source's, as `kind` says.
    pub src: u32,
    /// The patch's glossy interaction toward the point's reflector, or `u32::MAX`.
    pub node: u32,
    /// What `src` names.
    pub kind: TermKind,
    /// The weight, per channel.
    pub w: Rgb,
}

impl Term {
    /// A weight on patch `src`'s radiance through interaction `node`.
    pub(super) fn radiance(src: u32, node: u32, w: Rgb) -> Term {
        Term { src, node, kind: TermKind::Radiance, w }
    }

    /// A weight on what patch `src` sends a Lambertian receiver through a link.
    pub(super) fn linked(src: u32, node: u32, w: Rgb) -> Term {
        Term { src, node, kind: TermKind::Linked, w }
    }

    /// A weight on the indirect light patch `src` reflects.
    pub(super) fn indirect(src: u32, w: Rgb) -> Term {
        Term { src, node: u32::MAX, kind: TermKind::Indirect, w }
    }

    /// A weight on the emission of input polygon `src`.
    pub(super) fn emission(src: u32, w: Rgb) -> Term {
        Term { src, node: u32::MAX, kind: TermKind::Emission, w }
    }

    /// The term's radiance under the hierarchy's current solution; `clusters` holds the
    /// intensities of the view's cluster sources under it.
    pub fn value(&self, h: &Hierarchy, clusters: &[Rgb]) -> Rgb {
        let radiance = match self.kind {
            TermKind::Emission => h.emission[self.src as usize],
            TermKind::Radiance => h.source_radiance(self.src, self.node),
            TermKind::Cluster => clusters[self.src as usize],
            TermKind::Light => h.direct.colour[self.src as usize],
            TermKind::Linked => h.linked_radiance(self.src, self.node),
            TermKind::Indirect => h.indirect_radiance(self.src),
        };
        radiance * self.w
    }
}

/// The radiance of element `p` at point `x` (normal `n`) as terms weighted by `scale`: the
/// element's gathered radiance (emission included), corrected at the point for the links whose
/// form factor or visibility varies across the element.
pub(super) fn element_terms(
    Shading { tracer, h, .. }: Shading<'_>,
    p: u32,
    (x, n): (Vec3, Vec3),
    shadow: &mut ShadowSampler<'_>,
    detail_share: f32,
    scale: Rgb,
    terms: &mut Vec<Term>,
) {
    terms.push(Term::radiance(p, u32::MAX, scale));
    let rho_d = h.rho_d[h.patches[p as usize].geom.key.input as usize] * h.tint(p)[0] * scale;
    let links: Vec<usize> = pixel_detail_links(h, p, detail_share).collect();
    let mut seen: Vec<f32> = links
        .iter()
        .map(|&k| {
            let l = &h.detail_links[k];
            let src = &h.patches[l.src as usize].geom;
            let f = form_factor_point_patch(x, n, src);
            if l.vis < 1.0 && f > 0.0 {
                f * shadow.visible_fraction(tracer, x, n, src)
            } else {
                f
            }
        })
        .collect();
    share_glossy_variation(h, |i| &h.detail_links[links[i]], &mut seen, 1.0);
    for (&k, f) in links.iter().zip(seen) {
        let l = &h.detail_links[k];
        terms.push(Term::linked(l.src, l.src_node, rho_d * (f - l.ff)));
    }
    for (k, d) in pixel_emitters(h, p, detail_share) {
        let e = &h.direct.emitter_geoms[k];
        let f = form_factor_point_patch(x, n, e);
        let fv = if f > 0.0 { f * shadow.tally(tracer, x, (n, n), e).fraction() } else { 0.0 };
        let mean = d.map_or(0.0, |d| d.g);
        terms.push(Term::emission(h.direct.emitters[k], rho_d * (fv - mean * std::f32::consts::FRAC_1_PI)));
    }
}

/// The sampled emitters element `p`'s pixels evaluate at their own points, each with its index
/// among the hierarchy's emitters and what the element keeps of it: every one whose light the
/// element's mean holds at `detail_share` of its gathered light or more, and every one it faces
/// but found hidden from its points (only rays from a pixel's own points can tell whether a
/// sliver of it is seen there).
pub(super) fn pixel_emitters(
    h: &Hierarchy,
    p: u32,
    detail_share: f32,
) -> impl Iterator<Item = (usize, Option<&DirectIrradiance>)> + '_ {
    let d = &h.direct;
    let floor = detail_share * h.gather_weight[p as usize];
    let eg = &h.patches[p as usize].geom;
    (0..d.emitters.len()).filter_map(move |k| {
        let kept = d.emitters_of(p).find(|&(j, _)| j == k).map(|(_, d)| d);
        let e = &d.emitter_geoms[k];
        let wanted = match kept {
            Some(kept) => kept.g * std::f32::consts::FRAC_1_PI >= floor,
            None => e.key.input != eg.key.input && faces(eg, e, 0.0),
        };
        wanted.then_some((k, kept))
    })
}

/// The pieces of a glossy source each bring their radiance toward the element, constant over
/// it, while the light a point receives from each piece shifts with the point: toward a lower
/// point the bright reflection moves down the source too. Weighing each piece by its own form
/// factor at the point moved the light between the pieces and not with the reflection (a
/// sawtooth down every element of a wall beside a glossy one, 6% bright at its top edge and
/// 8-10% dark at its foot at 256x256). So the pieces of one glossy source share the variation
/// of their summed form factor and visibility across the element, which is geometry alone (a
/// contact line, a shadow), and each keeps its share of the element's value. `seen[i]` is link `i`'s form
/// factor times visibility summed over `count` points, replaced by its share.
pub(super) fn share_glossy_variation<'a>(
    h: &Hierarchy,
    link: impl Fn(usize) -> &'a DLink,
    seen: &mut [f32],
    count: f32,
) {
    let input = |l: &DLink| h.patches[l.src as usize].geom.key.input;
    // Per glossy source input: the summed seen form factors and the element's.
    let mut sums: Vec<(u32, f32, f32)> = Vec::new();
    for (i, &fv) in seen.iter().enumerate() {
        let l = link(i);
        if l.src_node == u32::MAX {
            continue;
        }
        let j = input(l);
        match sums.iter_mut().find(|s| s.0 == j) {
            Some(s) => {
                s.1 += fv;
                s.2 += count * l.ff;
            }
            None => sums.push((j, fv, count * l.ff)),
        }
    }
    for (i, fv) in seen.iter_mut().enumerate() {
        let l = link(i);
        if l.src_node == u32::MAX {
            continue;
        }
        if let Some(&(_, got, had)) = sums.iter().find(|s| s.0 == input(l)) {
            if had > 0.0 {
                *fv = count * l.ff * (got / had);
            }
        }
    }
}

/// Indices into `h.detail_links` of the links of element `p` that a pixel re-evaluates. A link
/// that brings under `detail_share` of the element's light cannot change the pixel by more than
/// that however its form factor varies: the element's value stands. Judged by refinement's
/// radiance weights, not the solution, so a re-lit view makes the same choices as a fresh one.
pub(super) fn pixel_detail_links(
    h: &Hierarchy,
    p: u32,
    detail_share: f32,
) -> impl Iterator<Item = usize> + '_ {
    let (s, e) = (h.detail_start[p as usize] as usize, h.detail_start[p as usize + 1] as usize);
    let floor = detail_share * h.gather_weight[p as usize];
    (s..e).filter(move |&k| {
        let l = &h.detail_links[k];
        l.ff * h.input_weights[h.patches[l.src as usize].geom.key.input as usize] >= floor
    })
}
