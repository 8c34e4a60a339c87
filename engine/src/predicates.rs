//! The labelling function's vocabulary: one bit per predicate in a vehicle's `u32` mask.
//!
//! The bit positions are the single source of truth shared by the world step (which writes
//! masks), the LTL monitors (which read them: a formula's proposition `in_stop_region` is bit
//! `Predicate::InStopRegion as u32`), the features (the ego's predicate block) and recordings.

/// One predicate of SPEC section 4, plus the option-specific lane predicates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Predicate {
    /// Footprint centre inside the stop region of the vehicle's own road.
    InStopRegion = 0,
    /// Negation of `InStopRegion` (the paper lists it as its own proposition).
    NotInStopRegion = 1,
    /// Sticky: the centre has been inside the stop region at some tick.
    HasEnteredStopRegion = 2,
    /// Sticky: the vehicle has been stopped (v <= stop speed) while inside its stop region.
    HasStoppedInStopRegion = 3,
    /// The footprint (oriented rectangle) overlaps the intersection box.
    InIntersection = 4,
    /// v > speed limit.
    OverSpeedLimit = 5,
    /// Centre on its road's surface and heading within 90 degrees of the road direction.
    OnRoute = 6,
    /// No OTHER vehicle's footprint overlaps the intersection box.
    IntersectionIsClear = 7,
    /// Stopped in its stop region, and no vehicle that stopped earlier is still waiting or
    /// crossing; stays true until it leaves the intersection.
    HigherPriority = 8,
    /// Ego only: the centre lies in the lane the running option started in.
    InInitialLane = 9,
    /// Ego only: the whole footprint lies inside the other lane than the initial one.
    InTargetLane = 10,
}

impl Predicate {
    /// Every predicate, in bit order.
    pub const ALL: [Predicate; 11] = [
        Predicate::InStopRegion,
        Predicate::NotInStopRegion,
        Predicate::HasEnteredStopRegion,
        Predicate::HasStoppedInStopRegion,
        Predicate::InIntersection,
        Predicate::OverSpeedLimit,
        Predicate::OnRoute,
        Predicate::IntersectionIsClear,
        Predicate::HigherPriority,
        Predicate::InInitialLane,
        Predicate::InTargetLane,
    ];

    /// The 8 predicates of the feature vector's phi_w block (SPEC section 8), in order.
    pub const FEATURE_BLOCK: [Predicate; 8] = [
        Predicate::InStopRegion,
        Predicate::HasEnteredStopRegion,
        Predicate::HasStoppedInStopRegion,
        Predicate::InIntersection,
        Predicate::OverSpeedLimit,
        Predicate::OnRoute,
        Predicate::IntersectionIsClear,
        Predicate::HigherPriority,
    ];

    /// The proposition name used in LTL formulas.
    pub const fn name(self) -> &'static str {
        match self {
            Predicate::InStopRegion => "in_stop_region",
            Predicate::NotInStopRegion => "not_in_stop_region",
            Predicate::HasEnteredStopRegion => "has_entered_stop_region",
            Predicate::HasStoppedInStopRegion => "has_stopped_in_stop_region",
            Predicate::InIntersection => "in_intersection",
            Predicate::OverSpeedLimit => "over_speed_limit",
            Predicate::OnRoute => "on_route",
            Predicate::IntersectionIsClear => "intersection_is_clear",
            Predicate::HigherPriority => "higher_priority",
            Predicate::InInitialLane => "in_initial_lane",
            Predicate::InTargetLane => "in_target_lane",
        }
    }

    /// Looks a proposition name up; `None` for names the world does not label.
    pub fn from_name(name: &str) -> Option<Predicate> {
        Predicate::ALL.into_iter().find(|p| p.name() == name)
    }

    /// This predicate's bit in a mask.
    pub const fn bit(self) -> u32 {
        1 << (self as u32)
    }

    /// Whether `mask` has this predicate set.
    pub const fn holds(self, mask: u32) -> bool {
        mask & self.bit() != 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_bits_are_distinct() {
        let mut seen = 0u32;
        for (i, p) in Predicate::ALL.into_iter().enumerate() {
            assert_eq!(p as usize, i, "ALL must be in bit order");
            assert_eq!(Predicate::from_name(p.name()), Some(p));
            assert_eq!(seen & p.bit(), 0);
            seen |= p.bit();
        }
        assert_eq!(Predicate::from_name("no_such_predicate"), None);
    }
}
