//! Gathering (section 3.3) and radiance within the hierarchy (section 3.4): Jacobi gathers
//! over the links, then push (unchanged, to the leaves) and pull (area-averaged, to the roots).

use glam::Vec3;
use rayon::prelude::*;

use super::gather_cluster::{BinnedFlux, Carrier};
use super::hierarchy::{DLink, Hierarchy, Member, NONE, NO_SHARES};
use super::links::NORMAL_BINS;
use super::{Phase, Progress, SolveError};
use crate::rgb::Rgb;

/// How an iteration ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IterationReport {
    /// Gathers done.
    pub iterations: u32,
    /// Relative change of the last gather.
    pub residual: f32,
}

impl Hierarchy {
    /// The radiance of patch `src` toward the receiver of a link: its direction-independent
    /// part plus, for a glossy source, its interaction's glossy radiance.
    #[inline]
    pub fn source_radiance(&self, src: u32, src_node: u32) -> Rgb {
        self.patches[src as usize].b + self.glossy_radiance(src_node)
    }

    /// The radiance of patch `src` toward a Lambertian receiver: [`Hierarchy::source_radiance`]
    /// without the emission of a sampled emitter, whose direct light reaches Lambertian
    /// surfaces through [`super::direct::DirectLight`] instead.
    #[inline]
    pub fn linked_radiance(&self, src: u32, src_node: u32) -> Rgb {
        self.source_radiance(src, src_node) - self.sampled_emission(src)
    }

    /// The emission of patch `p` when its polygon is a sampled emitter (uniform, so every
    /// patch of it has all of it), else black.
    #[inline]
    pub(super) fn sampled_emission(&self, p: u32) -> Rgb {
        let input = self.patches[p as usize].geom.key.input;
        if self.direct.is_sampled(input) {
            self.emission[input as usize]
        } else {
            Rgb::BLACK
        }
    }

    /// The glossy radiance of interaction `node` toward its receiver; black for [`NONE`].
    #[inline]
    fn glossy_radiance(&self, node: u32) -> Rgb {
        if node == NONE {
            Rgb::BLACK
        } else {
            self.nodes[node as usize].l
        }
    }

    /// What expanded link `l` brings its element, `F` times the source's radiance toward it
    /// (as a Lambertian receiver takes it, see [`Hierarchy::linked_radiance`]): with `shares`,
    /// the source's children's radiance weighed by their shares of `F`.
    #[inline]
    fn link_radiance(&self, l: &DLink, shares: [u16; 4]) -> Rgb {
        if shares == NO_SHARES {
            return self.linked_radiance(l.src, l.src_node) * l.ff;
        }
        let kids = self.patches[l.src as usize].children;
        // Weights normalised first: a radiance near f32::MAX times 65535 would overflow.
        let w = 1.0 / shares.iter().map(|&s| f32::from(s)).sum::<f32>();
        let mut b = Rgb::BLACK;
        for (c, s) in kids.into_iter().zip(shares) {
            b += self.patches[c as usize].b * (f32::from(s) * w);
        }
        (b - self.sampled_emission(l.src) + self.glossy_radiance(l.src_node)) * l.ff
    }

    /// The radiance of element `p` that has gathered `gathered` (reflected radiance at its
    /// polygon's reflectance): its emission and direct light added, its texture applied.
    #[inline]
    pub fn leaf_radiance(&self, p: u32, gathered: Rgb) -> Rgb {
        let e = self.emission[self.patches[p as usize].geom.key.input as usize];
        let [r, g] = self.tint(p);
        e * g + (self.direct_radiance(p) + gathered) * r
    }

    /// The indirect light leaf `p` reflects: its radiance less its emission and direct light.
    pub fn indirect_radiance(&self, p: u32) -> Rgb {
        let e = self.emission[self.patches[p as usize].geom.key.input as usize];
        let [r, g] = self.tint(p);
        self.patches[p as usize].b - e * g - self.direct_radiance(p) * r
    }

    /// [`Hierarchy::tints`] of patch `p`.
    #[inline]
    pub fn tint(&self, p: u32) -> [Rgb; 2] {
        self.tints.get(p as usize).copied().unwrap_or([Rgb::splat(1.0); 2])
    }

    /// Multiply every radiance of the solution by `c`, per channel: the solution under every
    /// emitter and light scaled alike by `c` (transport is linear and keeps channels apart).
    pub fn scale_radiance(&mut self, c: Rgb) {
        for p in &mut self.patches {
            p.b = p.b * c;
            p.bg = p.bg * c;
        }
        for n in &mut self.nodes {
            n.l = n.l * c;
            n.lg = n.lg * c;
        }
    }

    /// The lights' state of the solution: each input polygon's emission, then each light's colour.
    pub fn lights(&self) -> Vec<Rgb> {
        let colours = &self.direct.colour[..self.direct.punctual as usize];
        self.emission.iter().chain(colours).copied().collect()
    }

    /// Reset radiances to the emission alone (for a new solve over the same links).
    pub fn reset_radiance(&mut self) {
        for p in &mut self.patches {
            p.bg = Rgb::BLACK;
        }
        for n in &mut self.nodes {
            n.lg = Rgb::BLACK;
        }
        // Emission and direct light at the elements, their area averages above: the first
        // gather then carries the first bounce of everything that lights the scene.
        self.push_pull_all();
    }

    /// Bytes one gather allocates for its own buffers: gathered radiance per patch and per
    /// interaction, flux and near-link irradiance per cluster, irradiance per input polygon.
    pub fn gather_bytes(&self) -> usize {
        use std::mem::size_of;
        let per_cluster = size_of::<BinnedFlux>() + NORMAL_BINS * size_of::<Rgb>() + 4;
        (self.patches.len() * 2 + self.nodes.len()) * size_of::<Rgb>()
            + self.clusters.nodes.len() * per_cluster
            + self.roots.len() * size_of::<Rgb>()
            + (self.clinks.len() + self.nlinks.len()) * (size_of::<Rgb>() + size_of::<(Rgb, Vec3)>())
    }

    /// One Jacobi gather of the discrete three-point transport equation (the paper's eq. 2),
    ///
    /// `L_jk = E_jk + Σ_i L_ij R_kji`,
    ///
    /// the radiance leaving `j` toward `k` as its emission plus what each source `i` sends it,
    /// reflected toward `k`: a triple link carries `R_kji = π F_ji S_kji` at its interaction; a
    /// Lambertian reflector's radiance does not depend on `k`, so its links carry `ρ_j F_ji` at
    /// the element (and cluster links and ray links the same sum gathered otherwise). Then
    /// push/pull makes the hierarchy consistent. Returns the relative change.
    pub fn gather_once(&mut self) -> f32 {
        let bg: Vec<Rgb> = (0..self.patches.len())
            .into_par_iter()
            .with_min_len(256)
            .map(|p| {
                if let Some(rays) = self.ray_links.of(p as u32) {
                    return self.ray_gathered(rays, p as u32);
                }
                let (s, e) = (self.leaf_start[p] as usize, self.leaf_start[p + 1] as usize);
                if s == e {
                    return Rgb::BLACK;
                }
                let sum: Rgb =
                    (s..e).map(|k| self.link_radiance(&self.leaf_links[k], self.leaf_shares[k])).sum();
                sum * self.rho_d[self.patches[p].geom.key.input as usize]
            })
            .collect();
        let flux = if self.clinks.is_empty() && self.nlinks.is_empty() {
            Vec::new()
        } else {
            self.cluster_flux(Carrier::Lambertian)
        };
        // Triples from cluster sources carry sampled emitters' emission too.
        let glossy_flux = if self.ctlinks.is_empty() {
            Vec::new()
        } else if self.direct.emitters.is_empty() && !flux.is_empty() {
            flux.clone()
        } else {
            self.cluster_flux(Carrier::Glossy)
        };
        let lg: Vec<Rgb> = (0..self.nodes.len())
            .into_par_iter()
            .with_min_len(256)
            .map(|n| {
                let (s, e) = (self.tlink_start[n] as usize, self.tlink_start[n + 1] as usize);
                let from_patches: Rgb =
                    self.tlinks[s..e].iter().map(|l| self.source_radiance(l.src, l.src_node) * l.r).sum();
                let (s, e) = (self.ctlink_start[n] as usize, self.ctlink_start[n + 1] as usize);
                let from_clusters: Rgb = self.ctlinks[s..e]
                    .iter()
                    .map(|l| {
                        self.intensity(&glossy_flux, Member::Cluster(l.src), NONE, l.dir, Carrier::Glossy)
                            * l.r
                    })
                    .sum();
                from_patches + from_clusters
            })
            .collect();
        let from_clusters = self.gather_clusters(&flux);
        for (i, ((p, g), c)) in self.patches.iter_mut().zip(bg).zip(from_clusters).enumerate() {
            // A ray-linked element's rays see all it receives: no link adds to them.
            p.bg = if self.ray_links.of(i as u32).is_some() { g } else { g + c };
        }
        for (n, g) in self.nodes.iter_mut().zip(lg) {
            n.lg = g;
        }
        self.push_pull_all()
    }

    /// Push the gathered radiance down the patch and interaction trees and pull area averages
    /// back up; returns the relative change of the elements' radiance.
    fn push_pull_all(&mut self) -> f32 {
        let mut change = 0.0f64;
        let mut total = 0.0f64;
        for r in 0..self.roots.len() {
            let root = self.roots[r];
            let (c, t) = self.push_pull_patch(root, Rgb::BLACK);
            change += c;
            total += t;
        }
        let node_roots: Vec<u32> = {
            let mut v: Vec<u32> = self.node_roots.values().copied().collect();
            v.sort_unstable();
            v
        };
        for root in node_roots {
            let (c, t) = self.push_pull_node(root, Rgb::BLACK);
            change += c;
            total += t;
        }
        if !total.is_finite() {
            // An infinite radiance would read as no change at all.
            f32::INFINITY
        } else if total > 0.0 {
            (change / total) as f32
        } else {
            0.0
        }
    }

    /// Push `down` (gathered radiance of the ancestors) to the leaves, pull area averages back.
    /// Returns (area-weighted |change|, area-weighted |radiance|) over the leaves.
    fn push_pull_patch(&mut self, p: u32, down: Rgb) -> (f64, f64) {
        let here = down + self.patches[p as usize].bg;
        let patch = &self.patches[p as usize];
        let area = patch.geom.area;
        if patch.is_leaf() {
            let gathered = if self.ray_links.of(p).is_some() { patch.bg } else { here };
            let new = self.leaf_radiance(p, gathered);
            let change = ((new - patch.b).abs_sum() * area) as f64;
            let total = (new.abs_sum() * area) as f64;
            self.patches[p as usize].b = new;
            return (change, total);
        }
        let kids = patch.children;
        let (mut change, mut total) = (0.0, 0.0);
        let mut sum = Rgb::BLACK;
        for c in kids {
            let (dc, dt) = self.push_pull_patch(c, here);
            change += dc;
            total += dt;
            let child = &self.patches[c as usize];
            sum += child.b * child.geom.area;
        }
        self.patches[p as usize].b = sum / area.max(f32::MIN_POSITIVE);
        (change, total)
    }

    fn push_pull_node(&mut self, n: u32, down: Rgb) -> (f64, f64) {
        let here = down + self.nodes[n as usize].lg;
        let node = &self.nodes[n as usize];
        if node.children[0] == NONE {
            let here = here + self.direct.glossy_of(n);
            let area = self.patches[node.from as usize].geom.area;
            let change = ((here - node.l).abs_sum() * area) as f64;
            let total = (here.abs_sum() * area) as f64;
            self.nodes[n as usize].l = here;
            return (change, total);
        }
        let kids = node.children;
        let split = node.split;
        let (mut change, mut total) = (0.0, 0.0);
        let mut sum = Rgb::BLACK;
        let mut weight = 0.0f32;
        for c in kids.into_iter().filter(|&c| c != NONE) {
            let (dc, dt) = self.push_pull_node(c, here);
            change += dc;
            total += dt;
            // Area average over the end that was split.
            let a = self.node_weight(split, c);
            sum += self.nodes[c as usize].l * a;
            weight += a;
        }
        self.nodes[n as usize].l = sum / weight.max(f32::MIN_POSITIVE);
        (change, total)
    }

    /// Iterate gathers until the relative change falls under `tolerance` or `max_iterations`.
    pub fn iterate(
        &mut self,
        max_iterations: u32,
        tolerance: f32,
        progress: &dyn Progress,
    ) -> Result<IterationReport, SolveError> {
        let mut residual = f32::INFINITY;
        let mut iterations = 0;
        while iterations < max_iterations {
            if progress.cancelled() {
                return Err(SolveError::Cancelled);
            }
            super::check_process_memory()?;
            residual = self.gather_once();
            iterations += 1;
            progress.report(Phase::Gather, iterations as f32 / max_iterations as f32);
            if residual < tolerance || !residual.is_finite() {
                break;
            }
        }
        // An infinite radiance makes the change infinite or NaN: a result no caller can use,
        // whose statistics would carry no residual.
        if iterations > 0 && !residual.is_finite() {
            return Err(SolveError::Overflow);
        }
        progress.report(Phase::Gather, 1.0);
        Ok(IterationReport { iterations, residual })
    }
}

/// The factor `c` (per channel) with `new[i] = c ⊙ old[i]` for every `i`, when there is one: a
/// re-light that scales every emitter and light alike, whose solution is the old one times `c`.
/// Equal to within a float's rounding (1e-6 relative); a channel no light has is taken as 1.
pub fn common_scale(old: &[Rgb], new: &[Rgb]) -> Option<Rgb> {
    if old.len() != new.len() {
        return None;
    }
    let channel = |get: fn(&Rgb) -> f32| -> Option<f32> {
        let (o, n) = old.iter().zip(new).map(|(o, n)| (get(o), get(n))).max_by(|a, b| a.0.total_cmp(&b.0))?;
        if o <= 0.0 {
            return old.iter().zip(new).all(|(_, n)| get(n) == 0.0).then_some(1.0);
        }
        let c = n / o;
        let same = old
            .iter()
            .zip(new)
            .all(|(o, n)| (get(n) - c * get(o)).abs() <= 1e-6 * get(n).abs().max(c * get(o)));
        (same && c.is_finite()).then_some(c)
    };
    Some(Rgb::new(channel(|c| c.r)?, channel(|c| c.g)?, channel(|c| c.b)?))
}

#[cfg(test)]
mod tests {
    use super::common_scale;
    use crate::rgb::Rgb;

    #[test]
    fn a_common_scale_is_found_only_when_every_light_scales_alike() {
        let old = [Rgb::new(1.0, 2.0, 0.0), Rgb::BLACK, Rgb::new(4.0, 8.0, 0.0)];
        let new = [Rgb::new(3.0, 1.0, 0.0), Rgb::BLACK, Rgb::new(12.0, 4.0, 0.0)];
        assert_eq!(common_scale(&old, &new), Some(Rgb::new(3.0, 0.5, 1.0)));
        // One light changed alone, or a dark one lit: no common factor.
        let one = [Rgb::new(3.0, 1.0, 0.0), Rgb::BLACK, Rgb::new(4.0, 8.0, 0.0)];
        assert_eq!(common_scale(&old, &one), None);
        let lit = [Rgb::new(3.0, 1.0, 0.0), Rgb::splat(1.0), Rgb::new(12.0, 4.0, 0.0)];
        assert_eq!(common_scale(&old, &lit), None);
        assert_eq!(common_scale(&old, &old[..2]), None);
    }
}
