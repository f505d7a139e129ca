//! The glossy interaction trees (section 3): for each glossy reflector input `j`, one tree of
//! interactions `jk` whose root is `j` toward the root cluster. An interaction toward a cluster
//! splits the cluster (its receiver side) into the cluster tree's children, down to input
//! polygons; from there the patch rule of section 3.2 splits the end of larger area. How an
//! interaction splits is a function of the interaction alone, so every refinement that meets it
//! agrees, and a link toward any receiver, cluster or patch, finds the interaction holding it.

use super::estimate::{canonical_split, Side};
use super::hierarchy::{Hierarchy, Node, Target, NONE};
use crate::geometry::cluster::Child;
use crate::geometry::PatchGeom;
use crate::rgb::Rgb;

/// Key of the tree of interactions from reflector input `j` toward every receiving patch.
const TOWARD_RECEIVERS: u32 = u32::MAX - 1;
/// Key of the tree of interactions from reflector input `j` toward the eye.
const TOWARD_EYE: u32 = u32::MAX;

impl Hierarchy {
    /// The root of input `p`'s interactions toward every receiver, if it is a glossy reflector
    /// with any: its glossy radiance is the mean over the receivers.
    pub fn glossy_root(&self, p: u32) -> Option<u32> {
        self.node_roots.get(&(p, TOWARD_RECEIVERS)).copied()
    }

    /// The target a cluster's child names.
    fn child_target(&self, c: Child) -> Target {
        match c {
            Child::Cluster(d) => Target::Cluster(d),
            Child::Input(p) => Target::Patch(self.roots[p as usize]),
        }
    }

    fn target_geom(&self, to: Target) -> Option<&PatchGeom> {
        match to {
            Target::Patch(p) => Some(&self.patches[p as usize].geom),
            Target::Cluster(_) | Target::Eye => None,
        }
    }

    /// How interaction `(from, to)` splits: toward a cluster, the cluster; else the patch rule.
    fn node_split(&self, from: u32, to: Target) -> Side {
        match to {
            Target::Cluster(_) => Side::To,
            _ => canonical_split(&self.patches[from as usize].geom, self.target_geom(to), self.aeps_abs),
        }
    }

    /// The root interaction of reflector patch `from`'s tree toward `to`'s kind, made if new.
    fn root_node(&mut self, from: u32, to: Target) -> Option<u32> {
        let input = self.patches[from as usize].geom.key.input;
        let key = (input, if to == Target::Eye { TOWARD_EYE } else { TOWARD_RECEIVERS });
        if let Some(&n) = self.node_roots.get(&key) {
            return Some(n);
        }
        let root_to = match to {
            Target::Eye => Target::Eye,
            _ => self.child_target(self.clusters.root()?),
        };
        let idx = self.new_node(self.roots[input as usize], root_to, NONE);
        self.node_roots.insert(key, idx);
        Some(idx)
    }

    /// Index of interaction `(from, to)`, created with its ancestors by descending from the
    /// root along the canonical splits. Should the canonical path not reach it, the deepest
    /// interaction that contains it.
    pub fn ensure_node(&mut self, from: u32, to: Target) -> u32 {
        let Some(mut n) = self.root_node(from, to) else { return NONE };
        loop {
            let node = &self.nodes[n as usize];
            if node.from == from && node.to == to {
                return n;
            }
            let Some(c) = self.descend_index(n, from, to) else {
                return n;
            };
            if self.nodes[n as usize].is_leaf() {
                self.split_node(n);
            }
            n = self.nodes[n as usize].children[c];
        }
    }

    /// The deepest existing interaction containing `(from, to)`, if its tree exists.
    pub fn find_node(&self, from: u32, to: Target) -> Option<u32> {
        let input = self.patches[from as usize].geom.key.input;
        let key = (input, if to == Target::Eye { TOWARD_EYE } else { TOWARD_RECEIVERS });
        let mut n = *self.node_roots.get(&key)?;
        loop {
            let node = &self.nodes[n as usize];
            if (node.from == from && node.to == to) || node.is_leaf() {
                return Some(n);
            }
            match self.descend_index(n, from, to) {
                Some(c) if node.children[c] != NONE => n = node.children[c],
                _ => return Some(n),
            }
        }
    }

    /// Which child of interaction `n` leads toward `(from, to)`, when one does.
    fn descend_index(&self, n: u32, from: u32, to: Target) -> Option<usize> {
        let node = &self.nodes[n as usize];
        let side = if node.is_leaf() { self.node_split(node.from, node.to) } else { node.split };
        let fk = self.patches[node.from as usize].geom.key;
        let want_from = self.patches[from as usize].geom.key;
        let tree = &self.clusters;
        match (side, node.to, to) {
            (Side::From, _, _) if fk.depth < want_from.depth && fk.contains(want_from) => {
                Some(want_from.child_at(fk.depth + 1) as usize)
            }
            (Side::To, Target::Cluster(c), Target::Cluster(d)) if c != d && tree.contains(c, d) => {
                let ch = tree.child_toward_cluster(c, d)?;
                tree.nodes[c as usize].children.iter().position(|&x| x == ch)
            }
            (Side::To, Target::Cluster(c), Target::Patch(p)) => {
                let input = self.patches[p as usize].geom.key.input;
                if !tree.holds(c, input) {
                    return None;
                }
                let ch = tree.child_toward_input(c, input);
                tree.nodes[c as usize].children.iter().position(|&x| x == ch)
            }
            (Side::To, Target::Patch(t), Target::Patch(want)) => {
                let tk = self.patches[t as usize].geom.key;
                let want_to = self.patches[want as usize].geom.key;
                (tk.depth < want_to.depth && tk.contains(want_to))
                    .then(|| want_to.child_at(tk.depth + 1) as usize)
            }
            _ => None,
        }
    }

    fn new_node(&mut self, from: u32, to: Target, parent: u32) -> u32 {
        self.nodes.push(Node {
            from,
            to,
            parent,
            children: [NONE; 4],
            split: Side::None,
            l: Rgb::BLACK,
            lg: Rgb::BLACK,
        });
        (self.nodes.len() - 1) as u32
    }

    fn split_node(&mut self, n: u32) {
        let (from, to) = (self.nodes[n as usize].from, self.nodes[n as usize].to);
        let side = self.node_split(from, to);
        let mut kids = [NONE; 4];
        match (side, to) {
            (Side::From, _) => {
                if self.patches[from as usize].is_leaf() {
                    self.split_patch(from);
                }
                let pc = self.patches[from as usize].children;
                for c in 0..4 {
                    kids[c] = self.new_node(pc[c], to, n);
                }
            }
            (Side::To, Target::Cluster(c)) => {
                let halves = self.clusters.nodes[c as usize].children;
                for (slot, h) in halves.into_iter().enumerate() {
                    let t = self.child_target(h);
                    kids[slot] = self.new_node(from, t, n);
                }
            }
            (Side::To, Target::Patch(t)) => {
                if self.patches[t as usize].is_leaf() {
                    self.split_patch(t);
                }
                let pc = self.patches[t as usize].children;
                for c in 0..4 {
                    kids[c] = self.new_node(from, Target::Patch(pc[c]), n);
                }
            }
            _ => return,
        }
        let node = &mut self.nodes[n as usize];
        node.children = kids;
        node.split = side;
    }

    /// The area the pull averages a child interaction by: its receiver's when the split was on
    /// the receiving side, its reflector's otherwise.
    pub(super) fn node_weight(&self, split: Side, child: u32) -> f32 {
        let node = &self.nodes[child as usize];
        match (split, node.to) {
            (Side::To, Target::Patch(t)) => self.patches[t as usize].geom.area,
            (Side::To, Target::Cluster(c)) => self.clusters.nodes[c as usize].area,
            _ => self.patches[node.from as usize].geom.area,
        }
    }
}
