//! A cluster tree over the input polygons (Smits, Arvo and Greenberg 1994; Sillion 1995): a
//! binary bounding-volume hierarchy whose nodes carry what the solver's cluster bounds read:
//! an axis-aligned box, a bounding sphere, the area-weighted centroid, the total area and a cone
//! holding every member's normal.
//!
//! The tree is built top down by median splits of the members' centroids along the longest axis
//! of their bounds, ties broken by polygon index, so it is a pure function of the scene: the
//! same scene gives the same tree, whatever the thread count, and the hierarchy cache's key (the
//! scene's content) covers it. A cluster's members are a contiguous range of [`ClusterTree::order`],
//! so membership is a range test and area-weighted sampling a binary search.

use std::f32::consts::{FRAC_PI_2, PI};

use glam::{Vec2, Vec3};

use super::cone::Cone;
use crate::scene::{Polygon, Scene};

/// The point at parameter `uv` of a polygon, as [`PatchGeom::point`](super::PatchGeom::point) places it on the
/// polygon's root patch (folded square on a triangle, bilinear on a quad).
pub fn polygon_point(poly: &Polygon, uv: Vec2) -> Vec3 {
    let [a, b, c, d] = poly.vertices;
    if poly.is_triangle() {
        let (mut u, mut v) = (uv.x, uv.y);
        if u + v > 1.0 {
            u = 1.0 - u;
            v = 1.0 - v;
        }
        a + (b - a) * u + (c - a) * v
    } else {
        a.lerp(b, uv.x).lerp(d.lerp(c, uv.x), uv.y)
    }
}

/// "No cluster".
pub const NO_CLUSTER: u32 = u32::MAX;

/// A child of a cluster: a smaller cluster, or one input polygon.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Child {
    /// Index into [`ClusterTree::nodes`].
    Cluster(u32),
    /// Index of an input polygon.
    Input(u32),
}

/// One node of the cluster tree.
#[derive(Clone, Debug)]
pub struct Cluster {
    /// Lower corner of the bounding box of the members' vertices.
    pub lo: Vec3,
    /// Upper corner of that box.
    pub hi: Vec3,
    /// Centre of the bounding sphere (the box's centre).
    pub center: Vec3,
    /// Radius of the bounding sphere: the farthest member vertex from `center`.
    pub radius: f32,
    /// Area-weighted centroid of the members: where a link's direction and distance are taken.
    pub centroid: Vec3,
    /// Total area of the members.
    pub area: f32,
    /// `Σ A_m n_m` over the members: with the normal cone, their projected area toward any
    /// direction the cone lies wholly in front of.
    pub area_vector: Vec3,
    /// A cone holding every member's front normal.
    pub normals: NormalCone,
    /// First member in [`ClusterTree::order`].
    pub first: u32,
    /// Number of members.
    pub count: u32,
    /// Parent cluster, [`NO_CLUSTER`] for the root.
    pub parent: u32,
    /// The two halves.
    pub children: [Child; 2],
}

/// Which members of a cluster face a direction `d` (`n · d > 0`), as far as its normal cone
/// tells.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Facing {
    /// Every member faces `d`.
    All,
    /// No member faces `d`.
    None,
    /// Some may, some may not.
    Some,
}

/// A cone holding a set of normals, with what a facing test needs at hand.
#[derive(Clone, Copy, Debug)]
pub struct NormalCone {
    /// Unit axis.
    pub axis: Vec3,
    /// Half-angle in radians, in [0, π].
    pub half_angle: f32,
    /// `sin(half_angle)`, negative past a right angle (every normal within the cone faces a
    /// direction `d` when `axis · d > sin(half_angle)`).
    sin_half: f32,
}

impl NormalCone {
    /// The cone of axis `axis` (unit) and half-angle `half_angle`.
    pub fn new(axis: Vec3, half_angle: f32) -> NormalCone {
        let half_angle = half_angle.clamp(0.0, PI);
        // sin past π/2 is read as "no direction is faced by all": keep the test one-sided.
        let sin_half = if half_angle >= FRAC_PI_2 { f32::INFINITY } else { half_angle.sin() };
        NormalCone { axis, half_angle, sin_half }
    }

    /// As a plain cone of directions.
    pub fn cone(&self) -> Cone {
        Cone { axis: self.axis, half_angle: self.half_angle }
    }

    /// Which normals of this cone face direction `d` (unit): `All` when the angle between the
    /// axis and `d` plus the half-angle is under a right angle, `None` when the angle minus the
    /// half-angle is over one (cosines compared, a small margin keeping rounding from calling a
    /// member at the terminator one-sided).
    #[inline]
    pub fn facing(&self, d: Vec3) -> Facing {
        const MARGIN: f32 = 1e-4;
        let c = self.axis.dot(d);
        if c > self.sin_half + MARGIN {
            Facing::All
        } else if -c > self.sin_half + MARGIN {
            Facing::None
        } else {
            Facing::Some
        }
    }
}

/// The cluster tree of a scene.
#[derive(Clone, Debug)]
pub struct ClusterTree {
    /// Clusters; the root is node 0 when the scene has two or more polygons.
    pub nodes: Vec<Cluster>,
    /// Input polygons in tree order: cluster `c` holds `order[first..first + count]`.
    pub order: Vec<u32>,
    /// `position[p]`: where input `p` stands in `order`.
    pub position: Vec<u32>,
    /// The cluster that holds input `p` as a direct child ([`NO_CLUSTER`] for a lone polygon).
    pub holder: Vec<u32>,
    /// Running sums of member areas in tree order (`area_before[i]` is the area of
    /// `order[..i]`), for area-weighted sampling.
    area_before: Vec<f64>,
}

impl ClusterTree {
    /// Build the tree over every polygon of `scene`.
    pub fn new(scene: &Scene) -> ClusterTree {
        let k = scene.polygons.len();
        let centroids: Vec<Vec3> = scene.polygons.iter().map(|p| p.centroid()).collect();
        let mut order: Vec<u32> = (0..k as u32).collect();
        let mut tree = ClusterTree {
            nodes: Vec::with_capacity(k.saturating_sub(1)),
            order: Vec::new(),
            position: vec![0; k],
            holder: vec![NO_CLUSTER; k],
            area_before: Vec::new(),
        };
        if k >= 2 {
            // An explicit stack (not recursion): a degenerate scene could make the tree deep.
            tree.build(&centroids, &mut order);
        }
        for (i, &p) in order.iter().enumerate() {
            tree.position[p as usize] = i as u32;
        }
        let mut sum = 0.0f64;
        tree.area_before = std::iter::once(0.0)
            .chain(order.iter().map(|&p| {
                sum += f64::from(scene.polygons[p as usize].area);
                sum
            }))
            .collect();
        tree.order = order;
        tree.fill_bounds(scene);
        tree
    }

    /// Top-down median splits; nodes are numbered in creation order, so a parent precedes its
    /// children.
    fn build(&mut self, centroids: &[Vec3], order: &mut [u32]) {
        // (first, count, parent, which child of the parent)
        let mut stack: Vec<(u32, u32, u32, usize)> = vec![(0, order.len() as u32, NO_CLUSTER, 0)];
        while let Some((first, count, parent, slot)) = stack.pop() {
            let me = self.nodes.len() as u32;
            if parent != NO_CLUSTER {
                self.nodes[parent as usize].children[slot] = Child::Cluster(me);
            }
            let members = &mut order[first as usize..(first + count) as usize];
            let (lo, hi) = members
                .iter()
                .fold((Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)), |(lo, hi), &p| {
                    (lo.min(centroids[p as usize]), hi.max(centroids[p as usize]))
                });
            let extent = hi - lo;
            let axis = if extent.x >= extent.y && extent.x >= extent.z {
                0
            } else if extent.y >= extent.z {
                1
            } else {
                2
            };
            let half = members.len() / 2;
            members.select_nth_unstable_by(half, |&a, &b| {
                centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis]).then(a.cmp(&b))
            });
            self.nodes.push(Cluster {
                lo: Vec3::ZERO,
                hi: Vec3::ZERO,
                center: Vec3::ZERO,
                radius: 0.0,
                centroid: Vec3::ZERO,
                area: 0.0,
                area_vector: Vec3::ZERO,
                normals: NormalCone::new(Vec3::Z, PI),
                first,
                count,
                parent,
                children: [Child::Input(0); 2],
            });
            let halves = [(first, half as u32), (first + half as u32, count - half as u32)];
            for (slot, &(f, n)) in halves.iter().enumerate() {
                if n == 1 {
                    let p = order[f as usize];
                    self.nodes[me as usize].children[slot] = Child::Input(p);
                    self.holder[p as usize] = me;
                } else {
                    stack.push((f, n, me, slot));
                }
            }
        }
    }

    /// Boxes, spheres, centroids, areas and normal cones, children before parents.
    fn fill_bounds(&mut self, scene: &Scene) {
        for c in (0..self.nodes.len()).rev() {
            let node = &self.nodes[c];
            let members = &self.order[node.first as usize..(node.first + node.count) as usize];
            let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            let (mut area, mut weighted, mut normal_sum) = (0.0f64, Vec3::ZERO, Vec3::ZERO);
            for &p in members {
                let poly = &scene.polygons[p as usize];
                for v in poly.corners() {
                    lo = lo.min(*v);
                    hi = hi.max(*v);
                }
                area += f64::from(poly.area);
                weighted += poly.centroid() * poly.area;
                normal_sum += poly.normal * poly.area;
            }
            let center = 0.5 * (lo + hi);
            let radius = members
                .iter()
                .flat_map(|&p| scene.polygons[p as usize].corners().iter())
                .map(|v| (*v - center).length())
                .fold(0.0f32, f32::max);
            let area = area as f32;
            let axis = normal_sum.normalize_or_zero();
            let half_angle = if axis == Vec3::ZERO {
                PI
            } else {
                members
                    .iter()
                    .map(|&p| scene.polygons[p as usize].normal.dot(axis).clamp(-1.0, 1.0).acos())
                    .fold(0.0f32, f32::max)
            };
            let node = &mut self.nodes[c];
            node.lo = lo;
            node.hi = hi;
            node.center = center;
            node.radius = radius;
            node.centroid = if area > 0.0 { weighted / area } else { center };
            node.area = area;
            node.area_vector = normal_sum;
            node.normals = NormalCone::new(if axis == Vec3::ZERO { Vec3::Z } else { axis }, half_angle);
        }
    }

    /// The root: a cluster when the scene has two or more polygons, else the one polygon.
    pub fn root(&self) -> Option<Child> {
        match (self.nodes.is_empty(), self.position.len()) {
            (false, _) => Some(Child::Cluster(0)),
            (true, 1) => Some(Child::Input(0)),
            (true, _) => None,
        }
    }

    /// The input polygons of cluster `c`.
    pub fn members(&self, c: u32) -> &[u32] {
        let n = &self.nodes[c as usize];
        &self.order[n.first as usize..(n.first + n.count) as usize]
    }

    /// True when cluster `c` holds input polygon `p`.
    pub fn holds(&self, c: u32, p: u32) -> bool {
        let n = &self.nodes[c as usize];
        let at = self.position[p as usize];
        at >= n.first && at < n.first + n.count
    }

    /// True when cluster `outer` is `inner` or holds it.
    pub fn contains(&self, outer: u32, inner: u32) -> bool {
        let (o, i) = (&self.nodes[outer as usize], &self.nodes[inner as usize]);
        i.first >= o.first && i.first + i.count <= o.first + o.count
    }

    /// Which child of cluster `c` is or holds input polygon `p` (`p` must be a member).
    pub fn child_toward_input(&self, c: u32, p: u32) -> Child {
        self.nodes[c as usize]
            .children
            .into_iter()
            .find(|ch| match *ch {
                Child::Input(q) => q == p,
                Child::Cluster(d) => self.holds(d, p),
            })
            .unwrap_or(Child::Input(p))
    }

    /// Which child of cluster `c` is or holds cluster `d` (a proper descendant of `c`).
    pub fn child_toward_cluster(&self, c: u32, d: u32) -> Option<Child> {
        self.nodes[c as usize].children.into_iter().find(|ch| match *ch {
            Child::Input(_) => false,
            Child::Cluster(e) => self.contains(e, d),
        })
    }

    /// The member of cluster `c` at area fraction `u` in [0, 1) of its members in tree order,
    /// and the point at parameter `uv` on it: area-weighted sampling of the cluster's surface.
    pub fn sample(&self, scene: &Scene, c: u32, u: f32, uv: Vec2) -> (u32, Vec3) {
        let n = &self.nodes[c as usize];
        let (a, b) = (n.first as usize, (n.first + n.count) as usize);
        let (base, span) = (self.area_before[a], self.area_before[b] - self.area_before[a]);
        let target = base + f64::from(u.clamp(0.0, 1.0)) * span;
        // The first member whose running sum passes the target.
        let at = a + self.area_before[a + 1..=b].partition_point(|&s| s <= target).min(b - a - 1);
        let p = self.order[at];
        (p, polygon_point(&scene.polygons[p as usize], uv))
    }

    /// `Σ A_m max(0, n_m · d)` over the members of `node` (unit `d`): its projected area seen
    /// from far away in direction `d`, if no member hid another.
    pub fn projected_area(&self, scene: &Scene, node: Child, d: Vec3) -> f32 {
        match node {
            Child::Input(p) => {
                let poly = &scene.polygons[p as usize];
                poly.area * poly.normal.dot(d).max(0.0)
            }
            Child::Cluster(c) => {
                let n = &self.nodes[c as usize];
                match n.normals.facing(d) {
                    Facing::All => n.area_vector.dot(d).max(0.0),
                    Facing::None => 0.0,
                    Facing::Some => n.children.iter().map(|&ch| self.projected_area(scene, ch, d)).sum(),
                }
            }
        }
    }

    /// Depth of the deepest cluster (the root at 1), for cost bounds.
    pub fn depth(&self) -> usize {
        let mut depth = vec![0usize; self.nodes.len()];
        let mut deepest = 0;
        for c in 0..self.nodes.len() {
            let parent = self.nodes[c].parent;
            depth[c] = if parent == NO_CLUSTER { 1 } else { depth[parent as usize] + 1 };
            deepest = deepest.max(depth[c]);
        }
        deepest
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Cluster>()
            + (self.order.capacity() + self.position.capacity() + self.holder.capacity()) * 4
            + self.area_before.capacity() * 8
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rgb::Rgb;
    use crate::scene::{Camera, Material, MaterialId, Polygon};

    fn scene_of(quads: &[[Vec3; 4]]) -> Scene {
        Scene::new(
            quads
                .iter()
                .map(|q| Polygon::new(q, MaterialId(0), Rgb::BLACK, String::new()).unwrap())
                .collect(),
            vec![Material::lambertian("m", Rgb::splat(0.5))],
            Camera::look_at(Vec3::Z, Vec3::ZERO, Vec3::Y, 1.0),
        )
    }

    /// A row of `n` unit squares facing +z, every other one turned to face +x.
    fn row(n: usize) -> Scene {
        let quads: Vec<[Vec3; 4]> = (0..n)
            .map(|i| {
                let x = i as f32 * 2.0;
                if i % 2 == 0 {
                    [
                        Vec3::new(x, 0.0, 0.0),
                        Vec3::new(x + 1.0, 0.0, 0.0),
                        Vec3::new(x + 1.0, 1.0, 0.0),
                        Vec3::new(x, 1.0, 0.0),
                    ]
                } else {
                    [
                        Vec3::new(x, 0.0, 0.0),
                        Vec3::new(x, 1.0, 0.0),
                        Vec3::new(x, 1.0, 1.0),
                        Vec3::new(x, 0.0, 1.0),
                    ]
                }
            })
            .collect();
        scene_of(&quads)
    }

    #[test]
    fn every_cluster_bounds_its_members_and_the_halves_partition_it() {
        let scene = row(37);
        let tree = ClusterTree::new(&scene);
        assert_eq!(tree.nodes.len(), 36, "a binary tree over k leaves has k - 1 inner nodes");
        for (c, node) in tree.nodes.iter().enumerate() {
            let members = tree.members(c as u32);
            let area: f32 = members.iter().map(|&p| scene.polygons[p as usize].area).sum();
            assert!((area - node.area).abs() < 1e-4 * area);
            for &p in members {
                let poly = &scene.polygons[p as usize];
                for v in poly.corners() {
                    assert!((*v - node.center).length() <= node.radius * (1.0 + 1e-5) + 1e-6);
                }
                let off = poly.normal.dot(node.normals.axis).clamp(-1.0, 1.0).acos();
                assert!(off <= node.normals.half_angle + 1e-4, "cluster {c}: normal outside the cone");
                assert!(tree.holds(c as u32, p));
            }
            let halves: u32 = node
                .children
                .iter()
                .map(|ch| match *ch {
                    Child::Input(_) => 1,
                    Child::Cluster(d) => {
                        assert_eq!(tree.nodes[d as usize].parent, c as u32);
                        tree.nodes[d as usize].count
                    }
                })
                .sum();
            assert_eq!(halves, node.count);
        }
        for p in 0..37u32 {
            assert!(tree.holds(tree.holder[p as usize], p));
            assert_eq!(tree.child_toward_input(tree.holder[p as usize], p), Child::Input(p));
        }
    }

    #[test]
    fn a_polygon_point_is_its_root_patch_point() {
        let scene = row(3);
        let tri =
            Polygon::new(&scene.polygons[0].vertices[..3], MaterialId(0), Rgb::BLACK, String::new()).unwrap();
        for poly in [&scene.polygons[1], &tri] {
            let root = crate::geometry::PatchGeom::root(0, poly);
            for uv in [Vec2::new(0.1, 0.7), Vec2::new(0.8, 0.6), Vec2::new(0.5, 0.5)] {
                assert!((polygon_point(poly, uv) - root.point(uv)).length() < 1e-6);
            }
        }
    }

    #[test]
    fn a_cone_tells_which_directions_its_normals_face() {
        let cone = NormalCone::new(Vec3::Z, 0.3);
        assert_eq!(cone.facing(Vec3::Z), Facing::All);
        assert_eq!(cone.facing(-Vec3::Z), Facing::None);
        assert_eq!(cone.facing(Vec3::X), Facing::Some);
        // 0.3 rad off the axis on either side: one-sided up to 0.3 rad from the terminator.
        let tilt = |a: f32| Vec3::new(a.sin(), 0.0, a.cos());
        assert_eq!(cone.facing(tilt(FRAC_PI_2 - 0.31)), Facing::All);
        assert_eq!(cone.facing(tilt(FRAC_PI_2 - 0.29)), Facing::Some);
        assert_eq!(cone.facing(tilt(FRAC_PI_2 + 0.31)), Facing::None);
        assert_eq!(NormalCone::new(Vec3::Z, PI).facing(Vec3::Z), Facing::Some);
        assert_eq!(NormalCone::new(Vec3::Z, 1.7).facing(-Vec3::Z), Facing::Some);
    }

    #[test]
    fn sampling_by_area_lands_on_members_in_proportion_to_their_area() {
        // Two members, the second four times the first's area.
        let small = [Vec3::ZERO, Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::Y];
        let big = [
            Vec3::new(5.0, 0.0, 0.0),
            Vec3::new(7.0, 0.0, 0.0),
            Vec3::new(7.0, 2.0, 0.0),
            Vec3::new(5.0, 2.0, 0.0),
        ];
        let scene = scene_of(&[small, big]);
        let tree = ClusterTree::new(&scene);
        let n = 1000;
        let on_big = (0..n)
            .filter(|&i| tree.sample(&scene, 0, (i as f32 + 0.5) / n as f32, Vec2::splat(0.5)).0 == 1)
            .count();
        assert_eq!(on_big, 800, "stratified fractions split 1:4 exactly");
    }
}
