//! The ego's feature vector phi(s) (SPEC section 8): its layout, in one place.
//!
//! `[W, FEATURES]` row-major, every entry in [-1, 1]:
//! - `EGO` block (10): v, v_ref, e_y (from the reference lane), psi, yaw rate v tan(psi)/L,
//!   theta, lane (0/1), e_y_lane (from the nearest lane centre), previous a, previous psi_dot;
//!   each divided by its bound.
//! - `PREDICATES` block (8): the ego's `Predicate::FEATURE_BLOCK` bits as 0/1.
//! - 6 neighbour blocks of 13, in `NEIGHBOURS` order: h(x_ego - x_j), h(y_ego - y_j),
//!   v_j / v_max, a_j / a_max, waited_j / waited_scale, then j's 8 predicate bits; h is the
//!   horizon response sign(d) max(0, 1 - |d|/H). An absent neighbour is all zeros.

/// Length of the ego block.
pub const EGO: usize = 10;
/// Length of the predicate block.
pub const PREDICATES: usize = 8;
/// Length of one neighbour block.
pub const NEIGHBOUR: usize = 5 + PREDICATES;
/// The neighbour roles, in block order.
pub const NEIGHBOURS: [&str; 6] = [
    "ahead",
    "behind",
    "other_lane_ahead",
    "other_lane_behind",
    "cross_left",
    "cross_right",
];
/// Features per world.
pub const FEATURES: usize = EGO + PREDICATES + NEIGHBOURS.len() * NEIGHBOUR;

/// Offset of neighbour block `k`.
pub const fn neighbour_offset(k: usize) -> usize {
    EGO + PREDICATES + k * NEIGHBOUR
}

/// Human-readable names of every feature, in order (for exports and recordings).
pub fn names() -> Vec<String> {
    let mut v: Vec<String> = [
        "v", "v_ref", "e_y", "psi", "yaw_rate", "theta", "lane", "e_y_lane", "a", "psi_dot",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for p in crate::predicates::Predicate::FEATURE_BLOCK {
        v.push(p.name().to_string());
    }
    for n in NEIGHBOURS {
        for f in ["dx", "dy", "v", "a", "waited"] {
            v.push(format!("{n}.{f}"));
        }
        for p in crate::predicates::Predicate::FEATURE_BLOCK {
            v.push(format!("{n}.{}", p.name()));
        }
    }
    v
}

#[cfg(test)]
mod tests {
    #[test]
    fn layout_is_consistent() {
        assert_eq!(super::FEATURES, 96);
        assert_eq!(super::names().len(), super::FEATURES);
        assert_eq!(super::neighbour_offset(6), super::FEATURES);
    }
}
