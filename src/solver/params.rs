//! Solver parameters and the quality presets.

use serde::{Deserialize, Serialize};

use super::SolveError;

/// The refinement and iteration knobs (section 3.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SolverParams {
    /// Bound on the geometric (form-factor) error of a link, `π ΔF S`, radiance-weighted.
    pub feps: f32,
    /// Bound on the reflection error of a triple, `π ΔS F`, radiance-weighted.
    pub seps: f32,
    /// Bound on the secant part of the reflection error (the appendix's Ceps: the errors of
    /// `sec θi` and `sec θr`, which grow near grazing), radiance-weighted.
    #[serde(default = "default_ceps")]
    pub ceps: f32,
    /// Smallest patch area that may still be split, as a fraction of the scene's total surface
    /// area, so that the mesh does not change when the scene is scaled or moved.
    pub aeps: f32,
    /// Refinement passes: 1 weighs sources by an ambient estimate of their radiance; 2 solves
    /// that hierarchy and refines again with the solved radiances (BF refinement), which finds
    /// the links a bright part of a source needs (a floor under a lamp) at the cost of a second
    /// refinement and gather.
    #[serde(default = "default_refine_passes")]
    pub refine_passes: u32,
    /// What the first of two passes multiplies the glossy triples' Feps, Seps and Ceps by (the
    /// Lambertian links keep theirs). Its solution only weighs the second pass's sources, and
    /// the glossy light in it reaches them only through the Lambertian surfaces it falls on.
    #[serde(default = "default_first_pass_tolerance")]
    pub first_pass_tolerance: f32,
    /// Most Jacobi gather iterations.
    pub max_iterations: u32,
    /// Stop when the relative change of radiance falls under this.
    pub tolerance: f32,
    /// Jittered rays per visibility estimate between two patches.
    pub visibility_rays: u32,
    /// Eye samples per pixel side (the pixel gets `spp_side²` samples, box filtered).
    pub spp_side: u32,
    /// Shadow rays per eye sample and partly visible link, per side (`shadow_side²` rays,
    /// stratified over the source across the pixel's samples).
    pub shadow_side: u32,
    /// Share of an element's gathered light under which the image takes a link at the
    /// element's value instead of re-evaluating its form factor and shadow at each pixel: the
    /// image's main cost. `draft` 0.02; `normal` and `high` 0.002: at 0.005 or more, many
    /// small links skipped together leave pixels of a closed box 1.1-1.5% off E/(1-ρ).
    #[serde(default = "default_detail_share")]
    pub detail_share: f32,
    /// Final gather rays per side per eye sample on surfaces that cluster links light (their
    /// light is shared among members by normal alone): `final_gather²` cosine-distributed rays
    /// read the radiance of what they meet, so the first bounce of indirect light follows the
    /// real geometry; 0 takes the element's radiance instead. Pixels that take more eye samples
    /// (edges) take fewer rays per sample, so a pixel casts about `(spp_side final_gather)²`.
    #[serde(default = "default_final_gather")]
    pub final_gather: u32,
    /// Most further bounces a final gather ray takes where it meets a surface nearer than the
    /// size of the element there (whose one value cannot say how its light varies seen from so
    /// close), instead of reading the element's indirect light; 0 always reads the element.
    #[serde(default = "default_gather_bounces")]
    pub gather_bounces: u32,
    /// Rays per side per element by which the elements of surfaces that cluster links light
    /// gather their indirect light instead of through their links (see `solver::ray_links`);
    /// 0 keeps the links.
    #[serde(default = "default_ray_links")]
    pub ray_links: u32,
    /// Seed of every jittered sample.
    pub seed: u64,
    /// Most elements (leaf patches) a solve may create.
    pub max_elements: usize,
    /// Most linked triples a solve may create.
    pub max_triples: usize,
    /// Most megabytes (10^6 bytes) the links of a solve may take, counted as refinement makes
    /// them and again before the expansion to elements allocates: a job past it stops with
    /// [`SolveError::Limit`] instead of exhausting the machine.
    #[serde(default = "default_max_memory_mb")]
    pub max_memory_mb: usize,
    /// Whether refinement weighs each receiver by its importance for the render's camera
    /// (`solver::importance`): `off` refines the whole scene alike.
    #[serde(default)]
    pub importance: ImportanceMode,
}

/// Whether refinement weighs receivers by view importance.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImportanceMode {
    /// Every receiver counts whole: the hierarchy serves any camera.
    #[default]
    Off,
    /// Receivers count by what the render's camera can see of them.
    View,
}

impl std::str::FromStr for ImportanceMode {
    type Err = String;
    fn from_str(s: &str) -> Result<ImportanceMode, String> {
        match s {
            "off" => Ok(ImportanceMode::Off),
            "view" => Ok(ImportanceMode::View),
            _ => Err(format!("importance must be view or off, got {s:?}")),
        }
    }
}

/// The presets of the CLI and the service.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Quality {
    /// Fast previews.
    Draft,
    /// The default.
    Normal,
    /// Final images.
    High,
}

impl std::str::FromStr for Quality {
    type Err = String;
    fn from_str(s: &str) -> Result<Quality, String> {
        match s {
            "draft" => Ok(Quality::Draft),
            "normal" => Ok(Quality::Normal),
            "high" => Ok(Quality::High),
            _ => Err(format!("unknown quality {s:?}: expected draft, normal or high")),
        }
    }
}

impl Quality {
    /// The parameters of this preset. Chosen from measurements (`trirad bench trade`,
    /// docs/TRADE.md): past these bounds refinement buys little accuracy on the sample scenes,
    /// and `high` gains mostly from its denser eye and shadow sampling.
    pub fn params(self) -> SolverParams {
        let base = SolverParams {
            feps: 0.01,
            seps: 0.01,
            ceps: 0.01,
            aeps: 2e-3,
            refine_passes: default_refine_passes(),
            first_pass_tolerance: default_first_pass_tolerance(),
            detail_share: default_detail_share(),
            final_gather: default_final_gather(),
            gather_bounces: default_gather_bounces(),
            ray_links: default_ray_links(),
            max_iterations: 100,
            tolerance: 1e-4,
            visibility_rays: 32,
            spp_side: 2,
            // One shadow ray a sample, stratified over the pixel's four: over seeds 1-4 the
            // Cornell box at 256x256 erred 0.0665 against 0.065 with four a sample, in 0.9 s
            // instead of 1.5 s.
            shadow_side: 1,
            seed: 1,
            max_elements: 2_000_000,
            max_triples: 20_000_000,
            max_memory_mb: default_max_memory_mb(),
            importance: ImportanceMode::Off,
        };
        match self {
            Quality::Draft => SolverParams {
                feps: 0.05,
                seps: 0.05,
                ceps: 0.05,
                aeps: 6e-3,
                visibility_rays: 8,
                spp_side: 1,
                shadow_side: 2,
                tolerance: 1e-3,
                // Two refinement passes, as the others: with one, links are weighed by the
                // ambient estimate alone, blind to how a source's radiance varies over it, and a
                // room lit by a lamp on one wall came out 20-37% bright on the wall facing it and
                // 30-45% dark on the lamp's own (block 16 error 0.160 against 0.042 with two, for
                // 25% more time); the Cornell box 0.087 against 0.045 in the same time.
                refine_passes: 2,
                detail_share: 0.02,
                ..base
            },
            Quality::Normal => base,
            Quality::High => SolverParams {
                feps: 0.005,
                seps: 0.005,
                ceps: 0.005,
                // The finest Aeps of the sweep: on cube-slabs it took `high` from 0.116 to 0.090
                // at 128x128 (its glossy reflections need small elements), on the Cornell box it
                // costs nothing (docs/TRADE.md).
                aeps: 6e-4,
                visibility_rays: 64,
                spp_side: 3,
                shadow_side: 3,
                tolerance: 1e-5,
                ..base
            },
        }
    }
}

/// 16 rays an element: the lit 2CylinderEngine at `draft` (256x256, against 16384 spp) erred
/// 0.087 (block 16 0.036) in 10.0 s, against 0.124 (0.067) in 8.7 s through its cluster links;
/// 64 rays bought little more for twice the time.
fn default_ray_links() -> u32 {
    4
}

fn default_final_gather() -> u32 {
    8
}

fn default_gather_bounces() -> u32 {
    2
}

fn default_detail_share() -> f32 {
    0.002
}

fn default_refine_passes() -> u32 {
    2
}

/// The glossy suite at 128x128 (seed 1, `trirad compare --block 16` against 2048 spp) erred
/// the same to within 0.0001 at 1, 10 and 30 (block errors within 0.0002), the first pass
/// taking 1.3-9.8 s at 10 against 4.5-38.8 s at 1, and 30 saving little more. Held out, at
/// 96x96 against 8192 spp: corridor 0.0375 -> 0.0370, wall-lamp-glossy 0.0381 -> 0.0381.
fn default_first_pass_tolerance() -> f32 {
    10.0
}

fn default_max_memory_mb() -> usize {
    4096
}

fn default_ceps() -> f32 {
    Quality::Normal.params().ceps
}

impl Default for SolverParams {
    fn default() -> Self {
        Quality::Normal.params()
    }
}

impl SolverParams {
    /// Aeps in the scene's units of area.
    pub fn aeps_area(&self, scene: &crate::scene::Scene) -> f32 {
        self.aeps * scene.total_area()
    }

    /// Check every knob is in range; the message names the first that is not.
    pub fn validate(&self) -> Result<(), SolveError> {
        let pos = |name: &str, v: f32| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SolveError::Invalid(format!("{name} must be a positive finite number, got {v}")))
            }
        };
        pos("feps", self.feps)?;
        pos("seps", self.seps)?;
        pos("ceps", self.ceps)?;
        pos("tolerance", self.tolerance)?;
        pos("detail_share", self.detail_share)?;
        if !(self.aeps.is_finite() && self.aeps >= 1e-12 && self.aeps <= 1.0) {
            return Err(SolveError::Invalid(format!("aeps must be in [1e-12, 1], got {}", self.aeps)));
        }
        if self.max_iterations == 0 || self.max_iterations > 100_000 {
            return Err(SolveError::Invalid(format!(
                "max_iterations must be in 1..=100000, got {}",
                self.max_iterations
            )));
        }
        if self.visibility_rays == 0 || self.visibility_rays > 1024 {
            return Err(SolveError::Invalid(format!(
                "visibility_rays must be in 1..=1024, got {}",
                self.visibility_rays
            )));
        }
        if self.shadow_side == 0 || self.shadow_side > 16 {
            return Err(SolveError::Invalid(format!(
                "shadow_side must be in 1..=16, got {}",
                self.shadow_side
            )));
        }
        if !(1..=2).contains(&self.refine_passes) {
            return Err(SolveError::Invalid(format!(
                "refine_passes must be 1 or 2, got {}",
                self.refine_passes
            )));
        }
        if !(self.first_pass_tolerance.is_finite() && (1.0..=1000.0).contains(&self.first_pass_tolerance)) {
            return Err(SolveError::Invalid(format!(
                "first_pass_tolerance must be in [1, 1000], got {}",
                self.first_pass_tolerance
            )));
        }
        if self.max_memory_mb == 0 {
            return Err(SolveError::Invalid("max_memory_mb must be at least 1".into()));
        }
        if self.ray_links > 16 {
            return Err(SolveError::Invalid(format!("ray_links must be in 0..=16, got {}", self.ray_links)));
        }
        if self.final_gather > 64 {
            return Err(SolveError::Invalid(format!(
                "final_gather must be in 0..=64, got {}",
                self.final_gather
            )));
        }
        if self.gather_bounces > 8 {
            return Err(SolveError::Invalid(format!(
                "gather_bounces must be in 0..=8, got {}",
                self.gather_bounces
            )));
        }
        if self.spp_side == 0 || self.spp_side > 16 {
            return Err(SolveError::Invalid(format!("spp_side must be in 1..=16, got {}", self.spp_side)));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::{Quality, SolveError};

    #[test]
    fn the_presets_are_valid_and_a_gather_parameter_out_of_range_is_refused_by_name() {
        for q in [Quality::Draft, Quality::Normal, Quality::High] {
            assert!(q.params().validate().is_ok(), "{q:?}");
        }
        let refused = |edit: &dyn Fn(&mut super::SolverParams), name: &str| {
            let mut p = Quality::Normal.params();
            edit(&mut p);
            match p.validate() {
                Err(SolveError::Invalid(m)) => assert!(m.contains(name), "{m}"),
                other => panic!("{name}: {other:?}"),
            }
        };
        refused(&|p| p.gather_bounces = 9, "gather_bounces");
        refused(&|p| p.final_gather = 65, "final_gather");
        refused(&|p| p.ray_links = 17, "ray_links");
        let mut p = Quality::Normal.params();
        p.gather_bounces = 0;
        assert!(p.validate().is_ok(), "0 reads every element");
    }
}
