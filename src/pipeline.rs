//! One render from a scene to an image and its statistics: the sequence the CLI and the
//! service share (refine, gather, view, image), with the statistics contract of `docs/CONTRACTS.md`
//! ("Statistics contract").

use std::collections::BTreeMap;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::geometry::Tracer;
use crate::render::{render_mesh, render_transport, Image, View, ViewTransport};
use crate::rgb::Rgb;
use crate::scene::{Camera, Scene, Sky};
use crate::solver::importance::ViewImportance;
use crate::solver::{
    common_scale, solve_for_view, Hierarchy, ImportanceMode, Phase, Progress, SolveError, SolveReport,
    SolverParams,
};

/// What to render.
#[derive(Clone, Debug)]
pub struct RenderSettings {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Solver knobs.
    pub params: SolverParams,
    /// Emitted radiance overrides by material or node name.
    pub lights: BTreeMap<String, Rgb>,
    /// A camera replacing the scene's.
    pub camera: Option<Camera>,
    /// An environment radiance (none by default).
    pub sky: Option<Sky>,
    /// Exposure of PNG output in stops (EXR stays linear).
    pub exposure: f32,
    /// Also draw the element mesh over the image.
    pub mesh: bool,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 256,
            height: 256,
            params: SolverParams::default(),
            lights: BTreeMap::new(),
            camera: None,
            sky: None,
            exposure: 0.0,
            mesh: false,
        }
    }
}

impl RenderSettings {
    /// The camera the render sees `scene` through (its own unless replaced) and the image's
    /// width over height.
    pub fn eye<'a>(&'a self, scene: &'a Scene) -> (&'a Camera, f32) {
        (self.camera.as_ref().unwrap_or(&scene.camera), self.width as f32 / self.height.max(1) as f32)
    }
}

/// Largest exposure, in stops either way.
pub const MAX_EXPOSURE: f32 = 40.0;

/// Links counted by the kind of reflector they run through.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct LinksByKind {
    /// Triples through glossy reflectors (toward patches and toward the eye).
    pub glossy: usize,
    /// Form-factor links into Lambertian reflectors.
    pub lambertian: usize,
}

/// Seconds per phase.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Timings {
    /// Importing the scene (filled in by the caller that loaded it).
    pub load: f64,
    /// Refinement: the view-independent hierarchy plus the triples toward the eye.
    pub refine: f64,
    /// Gathering iterations.
    pub gather: f64,
    /// The view: eye triples and the image.
    pub image: f64,
    /// Everything.
    pub total: f64,
}

/// The statistics contract of `docs/CONTRACTS.md` ("Statistics contract"): the `--stats` file and the
/// service's render status.
///
/// Read back from the service's render records: a key a record lacks takes its default.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
#[serde(default)]
pub struct Stats {
    /// Input patches (k).
    pub input_patches: usize,
    /// Patches created (every node of the quadtrees).
    pub patches: usize,
    /// Elements: leaf patches.
    pub elements: usize,
    /// Linked interaction pairs: form-factor links plus glossy triples (eye included).
    pub triples: usize,
    /// Element triples the naive method would compute at the finest subdivision Aeps allows,
    /// the eye counted as one element.
    pub potential_triples: f64,
    /// Links by reflector kind.
    pub links_by_kind: LinksByKind,
    /// Triples toward the eye (part of `links_by_kind.glossy`).
    pub eye_triples: usize,
    /// Clusters in the cluster tree over the input polygons.
    pub clusters: usize,
    /// Links with a cluster at one end or both (part of `links_by_kind.lambertian`).
    pub cluster_links: usize,
    /// Rays kept as links by the elements that gather their indirect light by rays (not part
    /// of `triples`).
    pub ray_links: usize,
    /// Gather iterations.
    pub iterations: u32,
    /// Relative change of the last iteration.
    pub residual: f32,
    /// Degenerate triangles dropped at import.
    pub degenerate_dropped: usize,
    /// Seconds per phase.
    pub timings_s: Timings,
    /// `hit` when a cached hierarchy was reused, `miss` otherwise.
    pub cache: String,
    /// Memory of the hierarchy and the view, in MB.
    pub peak_mb: f64,
    /// Sentences for the user.
    pub warnings: Vec<String>,
    /// `view` when refinement weighed receivers by this render's camera, `off` when the
    /// hierarchy serves any camera.
    #[serde(default)]
    pub importance: ImportanceMode,
}

/// A finished render.
#[derive(Clone, Debug)]
pub struct RenderOutput {
    /// The image (linear radiance).
    pub image: Image,
    /// The element mesh over the image, when asked for.
    pub mesh: Option<Image>,
    /// Statistics.
    pub stats: Stats,
}

/// Why a render failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RenderError {
    /// From the solver.
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// Bad settings.
    #[error("{0}")]
    Invalid(String),
}

/// Check image settings.
pub fn validate(settings: &RenderSettings) -> Result<(), RenderError> {
    let ok = |v: u32| (1..=8192).contains(&v);
    if !ok(settings.width) || !ok(settings.height) {
        return Err(RenderError::Invalid(format!(
            "image size {}x{} out of range: width and height must be in 1..=8192",
            settings.width, settings.height
        )));
    }
    if (settings.width as u64) * (settings.height as u64) > 16_777_216 {
        return Err(RenderError::Invalid("image larger than 16 megapixels".into()));
    }
    for (name, c) in &settings.lights {
        if !c.is_finite() || c.r < 0.0 || c.g < 0.0 || c.b < 0.0 {
            return Err(RenderError::Invalid(format!(
                "light {name:?}: emission must be finite and non-negative"
            )));
        }
    }
    if !(settings.exposure.is_finite() && settings.exposure.abs() <= MAX_EXPOSURE) {
        return Err(RenderError::Invalid(format!(
            "exposure {} out of range: at most {MAX_EXPOSURE} stops either way",
            settings.exposure
        )));
    }
    settings.params.validate()?;
    Ok(())
}

/// A solved, view-independent hierarchy with what made it: the unit a cache keeps.
pub struct Solved {
    /// The hierarchy with converged radiance.
    pub hierarchy: Hierarchy,
    /// The solve's report.
    pub report: SolveReport,
}

/// Refine and gather (`scene` already has its light overrides applied), for any camera: the
/// parameters' `importance` is not read (see [`solve_for_render`]).
pub fn solve_scene(
    scene: &Scene,
    tracer: &Tracer,
    params: &SolverParams,
    progress: &dyn Progress,
) -> Result<Solved, RenderError> {
    let (hierarchy, report) = solve_for_view(scene, tracer, params, None, progress)?;
    Ok(Solved { hierarchy, report })
}

/// Refine and gather for one render (`scene` already has its light overrides applied): with
/// importance on, refined for the render's camera and image shape.
pub fn solve_for_render(
    scene: &Scene,
    tracer: &Tracer,
    settings: &RenderSettings,
    progress: &dyn Progress,
) -> Result<Solved, RenderError> {
    let params = &settings.params;
    let importance = (params.importance == ImportanceMode::View)
        .then(|| ViewImportance::trace(scene, tracer, settings.eye(scene), params.seed));
    let (hierarchy, report) = solve_for_view(scene, tracer, params, importance.as_ref(), progress)?;
    Ok(Solved { hierarchy, report })
}

/// Compute the view of a solved hierarchy and fill in the statistics.
pub fn view_scene(
    scene: &Scene,
    tracer: &Tracer,
    solved: &Solved,
    settings: &RenderSettings,
    progress: &dyn Progress,
) -> Result<RenderOutput, RenderError> {
    view_scene_keeping(scene, tracer, solved, settings, progress).map(|(out, _)| out)
}

/// A computed view kept for re-lighting: the pixels as terms over the solution, the eye
/// refinement (enough to draw the mesh picture later, [`mesh_picture`]), and the view's
/// statistics.
#[derive(Clone, Debug)]
pub struct KeptView {
    /// The pixels as terms.
    pub transport: ViewTransport,
    /// The eye triples and the eye refinement of the glossy reflectors.
    pub view: View,
    /// The statistics of the render that made it.
    pub stats: Stats,
    /// Its image, and the lights it was made under (see [`Hierarchy::lights`]).
    pub image: Image,
    lights: Vec<Rgb>,
}

impl KeptView {
    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.transport.bytes()
            + self.view.bytes()
            + self.image.pixels.capacity() * std::mem::size_of::<Rgb>()
            + self.lights.capacity() * std::mem::size_of::<Rgb>()
    }

    /// The image of this view under `solved` (the same scene, camera and refinement, any
    /// emission): a re-weighing of the kept terms, no rays. No mesh picture is drawn.
    pub fn relit(&self, solved: &Solved) -> RenderOutput {
        let t0 = Instant::now();
        let image = match common_scale(&self.lights, &solved.hierarchy.lights()) {
            // Every light scaled alike: so is every pixel.
            Some(c) => Image {
                width: self.image.width,
                height: self.image.height,
                pixels: self.image.pixels.iter().map(|&p| p * c).collect(),
            },
            None => self.transport.image(&solved.hierarchy),
        };
        let mut stats = self.stats.clone();
        stats.iterations = solved.report.iterations;
        stats.residual = solved.report.residual;
        stats.timings_s = Timings {
            load: 0.0,
            refine: 0.0,
            gather: solved.report.gather_s,
            image: t0.elapsed().as_secs_f64(),
            total: solved.report.gather_s + t0.elapsed().as_secs_f64(),
        };
        stats.warnings.extend(non_finite_warning(&image));
        RenderOutput { image, mesh: None, stats }
    }
}

/// The element mesh of `solved` drawn over `image` as seen from `camera`: through `kept`'s eye
/// refinement when there is one computed over this hierarchy, else by refining the eye triples
/// again (no image is shaded either way).
pub fn mesh_picture(
    scene: &Scene,
    tracer: &Tracer,
    (solved, kept): (&Solved, Option<&KeptView>),
    camera: &Camera,
    params: &SolverParams,
    image: &Image,
    progress: &dyn Progress,
) -> Result<Image, RenderError> {
    let h = &solved.hierarchy;
    let built;
    let view = match kept {
        Some(k) => &k.view,
        None => {
            built = View::build(scene, tracer, h, camera, params, progress)?;
            &built
        }
    };
    Ok(render_mesh(scene, tracer, h, view, image))
}

/// [`view_scene`], also returning the view as a [`KeptView`] for re-lighting.
pub fn view_scene_keeping(
    scene: &Scene,
    tracer: &Tracer,
    solved: &Solved,
    settings: &RenderSettings,
    progress: &dyn Progress,
) -> Result<(RenderOutput, KeptView), RenderError> {
    let t0 = Instant::now();
    progress.report(Phase::Image, 0.0);
    let camera = settings.eye(scene).0.clone();
    let h = &solved.hierarchy;
    let view = View::build(scene, tracer, h, &camera, &settings.params, progress)?;
    let eye_refine_s = t0.elapsed().as_secs_f64();
    let transport = render_transport(
        scene,
        tracer,
        h,
        &view,
        (settings.width, settings.height),
        &settings.params,
        progress,
    )?;
    let image = transport.image(h);
    let mesh = settings.mesh.then(|| render_mesh(scene, tracer, h, &view, &image));
    let image_s = t0.elapsed().as_secs_f64() - eye_refine_s;
    let (patches, elements) = view.patch_counts(h);
    progress.report(Phase::Image, 1.0);
    let warnings = scene_warnings(scene);
    let mut stats = Stats {
        input_patches: scene.polygons.len(),
        patches,
        elements,
        triples: h.dlinks.len()
            + h.clinks.len()
            + h.nlinks.len()
            + h.tlinks.len()
            + h.ctlinks.len()
            + view.triples,
        potential_triples: potential_triples(scene, h.aeps_abs),
        links_by_kind: LinksByKind {
            glossy: h.tlinks.len() + h.ctlinks.len() + view.triples,
            lambertian: h.dlinks.len() + h.clinks.len() + h.nlinks.len(),
        },
        eye_triples: view.triples,
        clusters: h.clusters.nodes.len(),
        cluster_links: h.clinks.len() + h.nlinks.len(),
        ray_links: h.ray_links.hits.len(),
        iterations: solved.report.iterations,
        residual: solved.report.residual,
        degenerate_dropped: scene.degenerate_dropped,
        importance: settings.params.importance,
        timings_s: Timings {
            load: 0.0,
            refine: solved.report.refine_s + eye_refine_s,
            gather: solved.report.gather_s,
            image: image_s,
            total: solved.report.refine_s + eye_refine_s + solved.report.gather_s + image_s,
        },
        cache: "miss".to_string(),
        peak_mb: (h.bytes() + view.bytes()) as f64 / 1e6,
        warnings,
    };
    // Kept without the image's own warning: each image re-weighed from it says its own.
    let kept = KeptView { transport, view, stats: stats.clone(), image: image.clone(), lights: h.lights() };
    stats.warnings.extend(non_finite_warning(&image));
    Ok((RenderOutput { image, mesh, stats }, kept))
}

/// What a render of `scene` (its light overrides applied) warns of before its image: the
/// importer's warnings, and a scene with nothing to light it.
pub fn scene_warnings(scene: &Scene) -> Vec<String> {
    let mut warnings = scene.warnings.clone();
    if !scene.has_emitter() && !warnings.iter().any(|w| w.starts_with("no emitter")) {
        warnings.push("no emitter: the image is black".to_string());
    }
    warnings
}

/// A warning when pixels of `image` are not finite numbers: a solver bug, said rather than
/// hidden (PNG shows them black, EXR keeps them).
pub fn non_finite_warning(image: &Image) -> Option<String> {
    let n = image.pixels.iter().filter(|p| !p.is_finite()).count();
    (n > 0).then(|| format!("{n} pixels are not finite numbers (a solver bug: please report the scene)"))
}

/// The whole render: apply light overrides, solve, view.
pub fn render_scene(
    scene: &Scene,
    settings: &RenderSettings,
    progress: &dyn Progress,
) -> Result<RenderOutput, RenderError> {
    validate(settings)?;
    let t0 = Instant::now();
    let mut scene = scene.clone();
    let unmatched = apply_lights(&mut scene, settings);
    let tracer = Tracer::new(&scene);
    let solved = solve_for_render(&scene, &tracer, settings, progress)?;
    let mut out = view_scene(&scene, &tracer, &solved, settings, progress)?;
    out.stats.warnings.extend(unmatched.iter().map(|name| unmatched_light(name)));
    out.stats.timings_s.total = t0.elapsed().as_secs_f64();
    Ok(out)
}

/// The warning for a light override that names nothing in the scene.
pub fn unmatched_light(name: &str) -> String {
    format!("light override {name:?} matches no emitting material, node or light")
}

/// The render's sky and light overrides applied to `scene` (a sky first, so `lights` may name
/// it); returns the override names that matched nothing.
pub fn apply_lights(scene: &mut Scene, settings: &RenderSettings) -> Vec<String> {
    if let Some(sky) = settings.sky {
        scene.set_sky(Some(sky.lights()));
    }
    let unmatched = scene.override_lights(&settings.lights);
    if scene.has_emitter() {
        scene.warnings.retain(|w| !w.starts_with("no emitter"));
    }
    unmatched
}

/// Elements of each input polygon at the finest subdivision Aeps allows (every split while
/// the area is above Aeps makes four).
pub fn finest_element_counts(scene: &Scene, aeps_abs: f32) -> Vec<f64> {
    scene
        .polygons
        .iter()
        .map(|p| {
            let mut n = 1.0f64;
            let mut a = p.area;
            while a > aeps_abs && n < 1e18 {
                a /= 4.0;
                n *= 4.0;
            }
            n
        })
        .collect()
}

/// Inputs above which [`potential_triples`] counts every pair as facing.
pub const FACING_TEST_INPUTS: usize = 1024;

/// Element triples of the naive method at the finest subdivision Aeps allows (the paper's
/// Table 1 count): for every reflecting input `j`, the elements of the inputs facing it as
/// sources, times its own, times the receivers facing it plus the eye. Facing tests, which
/// cost k² (a statistic must not cost more than the solve), are skipped (all pairs counted)
/// above [`FACING_TEST_INPUTS`] inputs.
pub fn potential_triples(scene: &Scene, aeps_abs: f32) -> f64 {
    let finest = finest_element_counts(scene, aeps_abs);
    let k = scene.polygons.len();
    let total: f64 = finest.iter().sum();
    let eps = 1e-6 * scene.scale();
    let faces = |a: usize, b: usize| {
        let (pa, pb) = (&scene.polygons[a], &scene.polygons[b]);
        let front = |p: &crate::scene::Polygon, q: &crate::scene::Polygon| {
            p.corners().iter().any(|c| q.normal.dot(*c - q.vertices[0]) > eps)
        };
        front(pa, pb) && front(pb, pa)
    };
    let mut sum = 0.0;
    for j in 0..k {
        if !scene.material_of(&scene.polygons[j]).reflects() {
            continue;
        }
        let (src, dst) = if k > FACING_TEST_INPUTS {
            (total - finest[j], total - finest[j])
        } else {
            let s: f64 =
                finest.iter().enumerate().filter(|&(i, _)| i != j && faces(i, j)).map(|(_, n)| n).sum();
            (s, s)
        };
        sum += src * finest[j] * (dst + 1.0);
    }
    sum
}

/// Re-gather a solved hierarchy under new emission (the links are kept, nothing is refined):
/// `scene` must be the scene that was solved, with its light overrides applied.
pub fn relight(
    scene: &Scene,
    solved: &Solved,
    params: &SolverParams,
    progress: &dyn Progress,
) -> Result<Solved, RenderError> {
    let t0 = Instant::now();
    let mut hierarchy = solved.hierarchy.clone();
    let before = hierarchy.lights();
    hierarchy.set_emission(scene);
    let (iterations, residual) = match common_scale(&before, &hierarchy.lights()) {
        // Every light scaled alike: the solution scales with them, no gather needed.
        Some(c) => {
            hierarchy.scale_radiance(c);
            (0, solved.report.residual)
        }
        // From the old solution: it converges in fewer gathers the less the light changed.
        None => {
            let it = hierarchy.iterate(params.max_iterations, params.tolerance, progress)?;
            (it.iterations, it.residual)
        }
    };
    let report = SolveReport { refine_s: 0.0, gather_s: t0.elapsed().as_secs_f64(), iterations, residual };
    Ok(Solved { hierarchy, report })
}
