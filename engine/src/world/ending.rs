//! How an episode ends (`Reason`) and what a world does then (`AutoReset`, Gymnasium's modes).

/// Why an episode ended (or `Running`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Reason {
    Running = 0,
    /// The ego's centre passed the end of the section.
    Goal = 1,
    /// The ego's footprint overlapped another vehicle's.
    Collision = 2,
    /// A monitored LTL formula was rejected.
    Violation = 3,
    /// The ego's centre left the road surface.
    OffRoad = 4,
    /// The episode reached `time.max_time` (a truncation, not a termination).
    Timeout = 5,
}

impl Reason {
    pub const ALL: [Reason; 6] = [
        Reason::Running,
        Reason::Goal,
        Reason::Collision,
        Reason::Violation,
        Reason::OffRoad,
        Reason::Timeout,
    ];

    /// The reason whose `name()` is `name`.
    pub fn from_name(name: &str) -> Option<Reason> {
        Reason::ALL.into_iter().find(|r| r.name() == name)
    }

    pub fn from_u8(x: u8) -> Reason {
        match x {
            1 => Reason::Goal,
            2 => Reason::Collision,
            3 => Reason::Violation,
            4 => Reason::OffRoad,
            5 => Reason::Timeout,
            _ => Reason::Running,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Reason::Running => "running",
            Reason::Goal => "goal",
            Reason::Collision => "collision",
            Reason::Violation => "violation",
            Reason::OffRoad => "off_road",
            Reason::Timeout => "timeout",
        }
    }

    /// A failure is a collision, a violation or leaving the road (SPEC 11, the paper's
    /// Table 1 arithmetic); a timeout is neither a success nor a failure.
    pub fn is_failure(self) -> bool {
        matches!(self, Reason::Collision | Reason::Violation | Reason::OffRoad)
    }
}

/// What happens to a world whose episode ended (gymnasium's vector-env modes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AutoReset {
    /// The world stays frozen (its outputs read "not active") until `reset_world`.
    Disabled,
    /// The step after the terminal one resets the world instead of stepping it, ignores its
    /// control, and reports reward 0 and the new episode's first features.
    NextStep,
    /// The terminal step itself resets the world: `features` holds the new episode's first
    /// features and `final_features` the terminal ones.
    SameStep,
}
