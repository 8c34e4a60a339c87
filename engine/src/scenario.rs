//! World generators: how a world is populated at reset (SPEC sections 3 and 11).
//!
//! A generator writes a `WorldSpec` (the ego first, then the other vehicles) from a seeded
//! `Rng`; the batch turns specs into its arrays. A world is therefore a pure function of
//! (generator, seed, world index, episode). Option training worlds implement `Generator`
//! outside the engine (the options library); `TrafficScenario` covers the paper's test and
//! training environments.

use crate::SLOTS;
use crate::config::{EngineConfig, ScenarioConfig};
use crate::layout::{Layout, Road};
use crate::rng::Rng;

/// What a vehicle is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Kind {
    /// The controlled vehicle (always slot 0).
    Ego = 0,
    /// A rule-following actor (the aggressive manual policy).
    Traffic = 1,
    /// A vehicle stopped for good (the second test environment's obstacle).
    Parked = 2,
}

impl Kind {
    pub fn from_u8(x: u8) -> Kind {
        match x {
            0 => Kind::Ego,
            1 => Kind::Traffic,
            _ => Kind::Parked,
        }
    }
}

/// One vehicle at reset, in its road's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct VehicleSpec {
    pub kind: Kind,
    pub road: Road,
    /// Lane index; the lateral position is the lane centre plus `lat_offset`.
    pub lane: u8,
    /// Footprint centre along the road, m.
    pub s: f32,
    /// Lateral offset from the lane centre, m (to the driver's left).
    pub lat_offset: f32,
    /// Heading relative to the road direction, rad.
    pub heading_offset: f32,
    /// Steering angle psi, rad (within the vehicle's bound; 0 = the wheel straight).
    pub steering: f32,
    /// Speed, m/s.
    pub v: f32,
    /// If it is already stopped in its stop region: how long ago it stopped, s (for queues
    /// at the all-way stop; earlier stops have priority).
    pub stopped_for: Option<f32>,
}

impl VehicleSpec {
    pub fn new(kind: Kind, road: Road, lane: u8, s: f32, v: f32) -> Self {
        VehicleSpec {
            kind,
            road,
            lane,
            s,
            lat_offset: 0.0,
            heading_offset: 0.0,
            steering: 0.0,
            v,
            stopped_for: None,
        }
    }
}

/// The vehicles of one world at reset: `vehicles[0]` is the ego.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldSpec {
    vehicles: [Option<VehicleSpec>; SLOTS],
    /// The lane the ego's first option starts in (features' e_y and lane predicates).
    pub reference_lane: u8,
}

impl Default for WorldSpec {
    fn default() -> Self {
        WorldSpec {
            vehicles: [None; SLOTS],
            reference_lane: 0,
        }
    }
}

impl WorldSpec {
    pub fn clear(&mut self) {
        *self = WorldSpec::default();
    }

    pub fn set_ego(&mut self, ego: VehicleSpec) {
        self.vehicles[0] = Some(VehicleSpec {
            kind: Kind::Ego,
            ..ego
        });
        self.reference_lane = ego.lane;
    }

    pub fn ego(&self) -> Option<&VehicleSpec> {
        self.vehicles[0].as_ref()
    }

    /// Adds a non-ego vehicle; false when every slot is taken.
    pub fn push(&mut self, v: VehicleSpec) -> bool {
        match self.vehicles[1..].iter_mut().find(|s| s.is_none()) {
            Some(slot) => {
                *slot = Some(v);
                true
            }
            None => false,
        }
    }

    /// Every vehicle with its slot.
    pub fn iter(&self) -> impl Iterator<Item = (usize, &VehicleSpec)> {
        self.vehicles
            .iter()
            .enumerate()
            .filter_map(|(i, v)| v.as_ref().map(|v| (i, v)))
    }

    /// Number of non-ego vehicles.
    pub fn others(&self) -> usize {
        self.vehicles[1..].iter().filter(|v| v.is_some()).count()
    }
}

/// Populates worlds. Implementations must be deterministic functions of `rng`.
pub trait Generator: Send + Sync {
    fn generate(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng, out: &mut WorldSpec);
}

/// Speed on the reference curve v_ref(d) = min(v_limit, sqrt(2 b d)) at distance `d` before
/// the stop point (SPEC section 3); the speed limit past it.
pub fn reference_speed(cfg: &EngineConfig, d_to_stop: f32) -> f32 {
    let v = (2.0 * cfg.traffic.comfortable_decel * d_to_stop.max(0.0)).sqrt();
    v.min(cfg.road.speed_limit)
}

/// True if `follower` (behind) keeps a feasible gap to `leader` (ahead) in the same lane:
/// bumper-to-bumper gap >= braking distance at the traffic brake bound + the minimum gap.
pub fn feasible_gap(cfg: &EngineConfig, follower: &VehicleSpec, leader: &VehicleSpec) -> bool {
    let gap = leader.s - follower.s - cfg.vehicle.length;
    let brake = follower.v * follower.v / (2.0 * cfg.traffic.max_brake);
    gap >= brake + cfg.traffic.min_gap
}

/// A random traffic vehicle anywhere on either road (either lane), before its stop point on the
/// reference speed curve or past the intersection at the speed limit; never between the stop
/// point and the end of the box. The traffic distribution of every generator.
pub fn sample_traffic(cfg: &EngineConfig, layout: &Layout, rng: &mut Rng) -> VehicleSpec {
    let road = if rng.chance(0.5) { Road::Main } else { Road::Cross };
    let lane = rng.below(2) as u8;
    let r = road as usize;
    let half = layout.half_length;
    // Allowed centre spans: before the stop point, and after the intersection box.
    let before = [layout.section[r][0] + half, layout.stop_point[r]];
    let after = [layout.box_s[r][1] + half + 0.5, layout.section[r][1] - half];
    let len_before = (before[1] - before[0]).max(0.0);
    let len_after = (after[1] - after[0]).max(0.0);
    let u = rng.range_f32(0.0, len_before + len_after);
    let (s, v) = if u < len_before {
        let s = before[0] + u;
        (s, reference_speed(cfg, layout.stop_point[r] - s))
    } else {
        (after[0] + (u - len_before), cfg.road.speed_limit)
    };
    VehicleSpec::new(Kind::Traffic, road, lane, s, v)
}

/// The ego in a random lane of the main road with its centre uniform on `x_range`, moving on
/// the reference curve min(v_limit, v_ref(d)) (SPEC 3).
pub fn spawn_ego_on_curve(
    cfg: &EngineConfig,
    layout: &Layout,
    x_range: [f32; 2],
    rng: &mut Rng,
) -> VehicleSpec {
    let lane = rng.below(2) as u8;
    let x = rng.range_f32(x_range[0], x_range[1]);
    let v = reference_speed(cfg, layout.stop_point[Road::Main as usize] - x);
    VehicleSpec::new(Kind::Ego, Road::Main, lane, x, v)
}

/// The paper's environments: the ego, an optional stopped car ahead, and random traffic.
#[derive(Clone, Debug)]
pub struct TrafficScenario {
    pub config: ScenarioConfig,
}

impl TrafficScenario {
    pub fn new(config: ScenarioConfig) -> Self {
        TrafficScenario { config }
    }

    /// Places the ego per the scenario's range, on the reference curve (SPEC 3): like every
    /// actor before a stop sign, so that every start can stop comfortably in the region.
    pub fn spawn_ego(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng) -> VehicleSpec {
        spawn_ego_on_curve(cfg, layout, self.config.ego_x, rng)
    }

    /// The stopped car's centre: uniform over the two pieces of the ego's lane that keep
    /// clear of the stop region and the box (SPEC 3), weighted by their lengths.
    pub fn stopped_car_s(&self, ego_s: f32, rng: &mut Rng) -> f32 {
        let c = &self.config;
        let before = [ego_s + c.stopped_car_min_ahead, c.stopped_car_max_x];
        let after = c.stopped_car_after;
        let len_before = (before[1] - before[0]).max(0.0);
        let len_after = after[1] - after[0];
        let u = rng.range_f32(0.0, len_before + len_after);
        if u < len_before {
            before[0] + u
        } else {
            (after[0] + (u - len_before)).min(after[1])
        }
    }

    /// Whether `cand` can join `spec`: no shared lane position closer than a feasible gap.
    fn fits(cfg: &EngineConfig, spec: &WorldSpec, cand: &VehicleSpec) -> bool {
        spec.iter().all(|(_, other)| {
            if other.road != cand.road || other.lane != cand.lane {
                return true;
            }
            if other.s <= cand.s {
                feasible_gap(cfg, other, cand)
            } else {
                feasible_gap(cfg, cand, other)
            }
        })
    }
}

impl Generator for TrafficScenario {
    fn generate(&self, cfg: &EngineConfig, layout: &Layout, rng: &mut Rng, out: &mut WorldSpec) {
        out.clear();
        let ego = self.spawn_ego(cfg, layout, rng);
        out.set_ego(ego);
        let c = &self.config;
        if rng.chance(c.stopped_car_probability) {
            let s = self.stopped_car_s(ego.s, rng);
            out.push(VehicleSpec::new(Kind::Parked, Road::Main, ego.lane, s, 0.0));
        }
        let n = c.cars[0] + rng.below(c.cars[1] - c.cars[0] + 1);
        for _ in 0..n {
            for _ in 0..c.spawn_tries {
                let cand = sample_traffic(cfg, layout, rng);
                if Self::fits(cfg, out, &cand) {
                    out.push(cand);
                    break;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ScenarioSet;

    #[test]
    fn generated_worlds_respect_gaps_and_counts() {
        let cfg = EngineConfig::default();
        let layout = Layout::new(&cfg);
        let set = ScenarioSet::default();
        for name in ["no-stopped-car", "stopped-car", "full-task"] {
            let sc = TrafficScenario::new(set.get(name).unwrap().clone());
            let mut spec = WorldSpec::default();
            let mut parked = 0;
            for i in 0..2000 {
                let mut rng = Rng::for_world(3, i, 0);
                sc.generate(&cfg, &layout, &mut rng, &mut spec);
                let ego = *spec.ego().unwrap();
                assert!(ego.s >= sc.config.ego_x[0] && ego.s <= sc.config.ego_x[1]);
                // On the reference curve: sqrt(2 b d) to the stop point (below the limit here).
                let d = layout.stop_point[0] - ego.s;
                let on_curve = (2.0 * cfg.traffic.comfortable_decel * d)
                    .sqrt()
                    .min(cfg.road.speed_limit);
                assert!((ego.v - on_curve).abs() < 1e-4, "{name} world {i}: ego {ego:?}");
                let vs: Vec<VehicleSpec> = spec.iter().map(|(_, v)| *v).collect();
                for a in &vs {
                    for b in &vs {
                        if std::ptr::eq(a, b) || a.road != b.road || a.lane != b.lane || a.s > b.s {
                            continue;
                        }
                        let exempt = a.kind == Kind::Ego && b.kind == Kind::Parked;
                        assert!(
                            exempt || feasible_gap(&cfg, a, b),
                            "{name} world {i}: {a:?} -> {b:?}"
                        );
                    }
                    if a.kind == Kind::Parked {
                        parked += 1;
                        assert_eq!(a.lane, ego.lane);
                        let before = a.s >= ego.s + 10.0 - 1e-4 && a.s <= 37.0 + 1e-4;
                        let after = a.s >= 53.5 - 1e-4 && a.s <= 88.0 + 1e-4;
                        assert!(before || after, "{name} world {i}: stopped car at {}", a.s);
                        // Its footprint keeps clear of the stop region and the box (40-51 m)
                        // by at least half a car length.
                        let (lo, hi) = (a.s - 2.0, a.s + 2.0);
                        assert!(hi <= 40.0 - 1.0 + 1e-4 || lo >= 51.0 + 0.5 - 1e-4, "{a:?}");
                        assert!(hi <= 90.0 && lo > ego.s - 2.0 + 4.0, "{a:?} ego {ego:?}");
                    }
                    if a.kind == Kind::Traffic {
                        // Never spawned between the stop point and the end of the box.
                        let r = a.road as usize;
                        assert!(a.s <= layout.stop_point[r] || a.s > layout.box_s[r][1] + 2.0);
                    }
                }
                // No two footprints overlap (axis-aligned at reset).
                for (x, a) in vs.iter().enumerate() {
                    for b in &vs[x + 1..] {
                        let (ax, ay) = Layout::to_world(a.road, a.s, layout.lane_centre_lat(a.road, a.lane));
                        let (bx, by) = Layout::to_world(b.road, b.s, layout.lane_centre_lat(b.road, b.lane));
                        let half = |v: &VehicleSpec| match v.road {
                            Road::Main => (2.0, 0.9),
                            Road::Cross => (0.9, 2.0),
                        };
                        let (ha, hb) = (half(a), half(b));
                        let apart = (ax - bx).abs() >= ha.0 + hb.0 || (ay - by).abs() >= ha.1 + hb.1;
                        assert!(apart, "{name} world {i}: {a:?} overlaps {b:?}");
                    }
                }
                let moving = vs.iter().filter(|v| v.kind == Kind::Traffic).count() as u32;
                assert!(moving <= sc.config.cars[1]);
            }
            let p = sc.config.stopped_car_probability;
            let frac = parked as f32 / 2000.0;
            assert!((frac - p).abs() < 0.05, "{name}: parked fraction {frac}");
        }
    }
}
