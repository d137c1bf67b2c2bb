//! Detail polygons (FvDFH 16.3.1, the seed's "Detalle de superficie"): polygons lying on a
//! base polygon whose properties win over the base's where they cover it (a window or a door
//! on a wall), without z-fighting. Each pipeline gives them priority in its own visibility
//! test, never a depth offset.

use std::collections::HashMap;

use bevy_ecs::prelude::*;

/// This entity's mesh polygons (its own `Mesh`, or its mesh children's) are detail polygons
/// of the coplanar polygons of the target's meshes (glTF `extras.foley.detail_of`).
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct DetailOf(pub Entity);

/// Where a batch object stands among coplanar detail polygons: `group` is the batch object at
/// the root of its detail chain (the base every detail of the chain lies on), `priority` the
/// chain's length down to it (0 for the base). Between two fragments of one group at the same
/// depth (within the tolerance) the higher priority wins; otherwise depth alone decides.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct DetailRank {
    /// The root base object, or [`DetailRank::NO_GROUP`].
    pub group: u32,
    /// Detail depth: 0 for the base, 1 for its details, 2 for theirs...
    pub priority: u32,
}

impl DetailRank {
    /// Marks an object outside every detail relation.
    pub const NO_GROUP: u32 = u32::MAX;
    /// An object neither a base nor a detail.
    pub const NONE: Self = Self {
        group: Self::NO_GROUP,
        priority: 0,
    };

    /// Whether the object takes part in a detail relation (base or detail).
    #[must_use]
    #[inline]
    pub fn is_ranked(self) -> bool {
        self.group != Self::NO_GROUP
    }

    /// Whether a fragment of `self` wins over one of `other` at the same depth: same group,
    /// higher priority.
    #[must_use]
    #[inline]
    pub fn over(self, other: Self) -> bool {
        self.group == other.group && self.is_ranked() && self.priority > other.priority
    }

    /// Whether `self` and `other` are ranked in the same group (the depth tolerance applies
    /// between them).
    #[must_use]
    #[inline]
    pub fn related(self, other: Self) -> bool {
        self.group == other.group && self.is_ranked()
    }
}

impl Default for DetailRank {
    fn default() -> Self {
        Self::NONE
    }
}

/// The ranks of batch objects, given each object's entity, its parent (`ChildOf`), the
/// `DetailOf` target of the object or of its parent, per object. An object's bases are the
/// objects whose entity, or whose parent, is the target. A chain that loops or names no mesh
/// leaves its objects unranked (the importer refuses both with a message; this only keeps a
/// world built by hand from hanging).
#[must_use]
pub fn detail_ranks(
    entities: &[Entity],
    parents: &[Option<Entity>],
    targets: &[Option<Entity>],
) -> Vec<DetailRank> {
    let n = entities.len();
    // Objects by the entity that a `DetailOf` may name: their own, and their parent.
    let mut by_target: HashMap<Entity, u32> = HashMap::new();
    for (o, (e, p)) in entities.iter().zip(parents).enumerate() {
        by_target.entry(*e).or_insert(o as u32);
        if let Some(p) = p {
            by_target.entry(*p).or_insert(o as u32);
        }
    }
    let base_of: Vec<Option<u32>> = targets
        .iter()
        .map(|t| t.and_then(|t| by_target.get(&t).copied()))
        .collect();
    let mut ranks = vec![DetailRank::NONE; n];
    for o in 0..n {
        if base_of[o].is_none() {
            continue;
        }
        // Walk down to the root, at most n steps (a longer walk is a loop).
        let (mut at, mut priority) = (o, 0u32);
        while let Some(b) = base_of[at] {
            at = b as usize;
            priority += 1;
            if priority as usize > n {
                break;
            }
        }
        if priority as usize > n {
            continue;
        }
        let root = at as u32;
        ranks[o] = DetailRank {
            group: root,
            priority,
        };
        ranks[at] = DetailRank {
            group: root,
            priority: 0,
        };
    }
    // Every object of a base node (a node's several primitives) shares the base's group: the
    // walk above marked only the one the target maps to.
    for (o, (e, p)) in entities.iter().zip(parents).enumerate() {
        if ranks[o].is_ranked() {
            continue;
        }
        for key in [Some(*e), *p].into_iter().flatten() {
            if let Some(&b) = by_target.get(&key) {
                let r = ranks[b as usize];
                if r.is_ranked() && r.priority == 0 && b as usize != o {
                    ranks[o] = r;
                }
            }
        }
    }
    ranks
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chains_rank_by_depth_and_loops_stay_unranked() {
        let mut world = World::new();
        let e: Vec<Entity> = (0..5).map(|_| world.spawn_empty().id()).collect();
        // 0 base, 1 detail of 0, 2 detail of 1, 3 and 4 a loop.
        let targets = [None, Some(e[0]), Some(e[1]), Some(e[4]), Some(e[3])];
        let ranks = detail_ranks(&e, &[None; 5], &targets);
        assert_eq!(
            ranks[0],
            DetailRank {
                group: 0,
                priority: 0
            }
        );
        assert_eq!(
            ranks[1],
            DetailRank {
                group: 0,
                priority: 1
            }
        );
        assert_eq!(
            ranks[2],
            DetailRank {
                group: 0,
                priority: 2
            }
        );
        assert!(!ranks[3].is_ranked() && !ranks[4].is_ranked());
        assert!(ranks[2].over(ranks[1]) && !ranks[0].over(ranks[1]));
    }
}
