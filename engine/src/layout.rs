//! Road geometry derived from the config, in the form the world step uses.
//!
//! Each road has its own frame: `s` runs along the driving direction and `lat` points to the
//! driver's left. Main road (+x): (s, lat) = (x, y). Cross road (+y): (s, lat) = (y, -x).
//! Lane 0 is the right lane of each road, lane 1 the left one.

use crate::config::EngineConfig;

/// Which road a vehicle drives on.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Road {
    /// Runs along +x; the ego's road.
    Main = 0,
    /// Runs along +y.
    Cross = 1,
}

impl Road {
    pub fn from_u8(x: u8) -> Road {
        if x == 0 { Road::Main } else { Road::Cross }
    }
}

/// Derived geometry, all in metres; f32 for the hot loop.
#[derive(Clone, Debug, PartialEq)]
pub struct Layout {
    pub lane_width: f32,
    /// Intersection box, world frame.
    pub box_x: [f32; 2],
    pub box_y: [f32; 2],
    /// Per road (index `Road as usize`): section start and end along s.
    pub section: [[f32; 2]; 2],
    /// Per road: the road surface's lateral range [lo, hi] in its own lat coordinate.
    pub surface_lat: [[f32; 2]; 2],
    /// Per road: stop region along s, and its middle (the stop point).
    pub stop_region: [[f32; 2]; 2],
    pub stop_point: [f32; 2],
    /// Per road: the intersection box along s.
    pub box_s: [[f32; 2]; 2],
    /// Distance from the rear axle to the footprint centre along the heading.
    pub centre_offset: f32,
    pub half_length: f32,
    pub half_width: f32,
}

impl Layout {
    pub fn new(cfg: &EngineConfig) -> Layout {
        let r = &cfg.road;
        let w = r.lane_width;
        let box_x = [r.cross_x, r.cross_x + 2.0 * w];
        let box_y = [0.0, 2.0 * w];
        let main_stop = [r.cross_x - r.stop_region_length, r.cross_x];
        let cross_stop = [-r.stop_region_length, 0.0];
        Layout {
            lane_width: w,
            box_x,
            box_y,
            section: [[0.0, r.main_end], [r.cross_start, r.cross_end]],
            surface_lat: [[0.0, 2.0 * w], [-box_x[1], -box_x[0]]],
            stop_region: [main_stop, cross_stop],
            stop_point: [
                0.5 * (main_stop[0] + main_stop[1]),
                0.5 * (cross_stop[0] + cross_stop[1]),
            ],
            box_s: [box_x, box_y],
            centre_offset: 0.5 * cfg.vehicle.length - cfg.vehicle.rear_overhang,
            half_length: 0.5 * cfg.vehicle.length,
            half_width: 0.5 * cfg.vehicle.width,
        }
    }

    /// Lateral coordinate (road frame) of a lane's centreline.
    pub fn lane_centre_lat(&self, road: Road, lane: u8) -> f32 {
        self.surface_lat[road as usize][0] + (f32::from(lane) + 0.5) * self.lane_width
    }

    /// The road's direction of travel, rad.
    pub fn heading(road: Road) -> f32 {
        match road {
            Road::Main => 0.0,
            Road::Cross => std::f32::consts::FRAC_PI_2,
        }
    }

    /// World-frame footprint centre of a vehicle at road position (s, lat).
    pub fn to_world(road: Road, s: f32, lat: f32) -> (f32, f32) {
        match road {
            Road::Main => (s, lat),
            Road::Cross => (-lat, s),
        }
    }

    /// Road-frame (s, lat) of a world-frame point.
    pub fn to_road(road: Road, x: f32, y: f32) -> (f32, f32) {
        match road {
            Road::Main => (x, y),
            Road::Cross => (y, -x),
        }
    }

    /// Nearest lane index (0 or 1) for a lateral coordinate on `road`.
    pub fn nearest_lane(&self, road: Road, lat: f32) -> u8 {
        let mid = self.surface_lat[road as usize][0] + self.lane_width;
        u8::from(lat >= mid)
    }
}

/// Separating-axis test for two oriented rectangles given by centre, unit heading (c, s) and
/// half extents (length along heading, width across). Touching counts as overlapping.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn obb_overlap(
    ax: f32,
    ay: f32,
    ac: f32,
    as_: f32,
    bx: f32,
    by: f32,
    bc: f32,
    bs: f32,
    hl: f32,
    hw: f32,
) -> bool {
    let dx = bx - ax;
    let dy = by - ay;
    // Projections of b's axes on a's axes.
    let cc = (ac * bc + as_ * bs).abs();
    let cs = (ac * bs - as_ * bc).abs();
    // Axis u_a = (ac, as).
    let sep_ua = (dx * ac + dy * as_).abs() > hl + hl * cc + hw * cs;
    // Axis n_a = (-as, ac).
    let sep_na = (-dx * as_ + dy * ac).abs() > hw + hl * cs + hw * cc;
    // Axis u_b.
    let sep_ub = (dx * bc + dy * bs).abs() > hl + hl * cc + hw * cs;
    // Axis n_b.
    let sep_nb = (-dx * bs + dy * bc).abs() > hw + hl * cs + hw * cc;
    !(sep_ua | sep_na | sep_ub | sep_nb)
}

/// Separating-axis test of an oriented rectangle against an axis-aligned box.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub fn obb_overlaps_aabb(
    x: f32,
    y: f32,
    c: f32,
    s: f32,
    hl: f32,
    hw: f32,
    box_x: [f32; 2],
    box_y: [f32; 2],
) -> bool {
    let bhx = 0.5 * (box_x[1] - box_x[0]);
    let bhy = 0.5 * (box_y[1] - box_y[0]);
    let dx = 0.5 * (box_x[0] + box_x[1]) - x;
    let dy = 0.5 * (box_y[0] + box_y[1]) - y;
    let ac = c.abs();
    let as_ = s.abs();
    let sep_x = dx.abs() > bhx + hl * ac + hw * as_;
    let sep_y = dy.abs() > bhy + hl * as_ + hw * ac;
    let sep_u = (dx * c + dy * s).abs() > hl + bhx * ac + bhy * as_;
    let sep_n = (-dx * s + dy * c).abs() > hw + bhx * as_ + bhy * ac;
    !(sep_x | sep_y | sep_u | sep_n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference overlap test: rasterise both rectangles' corner polygons and check whether
    /// any point of a fine grid lies in both (independent of the SAT formulation).
    fn sampled_overlap(a: (f32, f32, f32), b: (f32, f32, f32), hl: f32, hw: f32) -> bool {
        let inside = |p: (f32, f32), r: (f32, f32, f32)| {
            let (c, s) = (r.2.cos(), r.2.sin());
            let dx = p.0 - r.0;
            let dy = p.1 - r.1;
            (dx * c + dy * s).abs() <= hl && (-dx * s + dy * c).abs() <= hw
        };
        let n = 120;
        for i in 0..=n {
            for j in 0..=n {
                let p = (
                    a.0 - 2.5 * hl + 5.0 * hl * i as f32 / n as f32,
                    a.1 - 2.5 * hl + 5.0 * hl * j as f32 / n as f32,
                );
                if inside(p, a) && inside(p, b) {
                    return true;
                }
            }
        }
        false
    }

    #[test]
    fn obb_matches_sampled_reference_away_from_grazing() {
        let mut rng = crate::rng::Rng::new(11);
        let (hl, hw) = (2.0, 0.9);
        let mut checked = 0;
        for _ in 0..400 {
            let a = (0.0, 0.0, rng.range_f32(-3.2, 3.2));
            let b = (
                rng.range_f32(-5.0, 5.0),
                rng.range_f32(-5.0, 5.0),
                rng.range_f32(-3.2, 3.2),
            );
            let sat = obb_overlap(
                a.0,
                a.1,
                a.2.cos(),
                a.2.sin(),
                b.0,
                b.1,
                b.2.cos(),
                b.2.sin(),
                hl,
                hw,
            );
            // Shrunk and grown copies bracket the grid's resolution: only decide clear cases.
            let grown = sampled_overlap(a, b, hl + 0.1, hw + 0.1);
            let shrunk = sampled_overlap(a, b, hl - 0.1, hw - 0.1);
            if grown == shrunk {
                assert_eq!(sat, grown, "a={a:?} b={b:?}");
                checked += 1;
            }
        }
        assert!(checked > 300);
    }

    #[test]
    fn aabb_test_agrees_with_obb_test_on_a_box() {
        // A 6 x 6 box is an OBB with equal half extents 3 x 3 when heading 0.
        let mut rng = crate::rng::Rng::new(5);
        for _ in 0..2000 {
            let (x, y, th) = (
                rng.range_f32(40.0, 56.0),
                rng.range_f32(-5.0, 11.0),
                rng.range_f32(-3.2, 3.2),
            );
            let got = obb_overlaps_aabb(x, y, th.cos(), th.sin(), 2.0, 0.9, [45.0, 51.0], [0.0, 6.0]);
            // Reference: sample points of the vehicle rectangle.
            let mut hit = false;
            for i in 0..=40 {
                for j in 0..=20 {
                    let u = -2.0 + 4.0 * i as f32 / 40.0;
                    let v = -0.9 + 1.8 * j as f32 / 20.0;
                    let px = x + u * th.cos() - v * th.sin();
                    let py = y + u * th.sin() + v * th.cos();
                    hit |= (45.0..=51.0).contains(&px) && (0.0..=6.0).contains(&py);
                }
            }
            if hit {
                assert!(got, "sampled overlap but SAT says clear: {x} {y} {th}");
            }
            // SAT may report overlap where the sampling grid misses a sliver; bound that gap.
            if got && !hit {
                let near = obb_overlaps_aabb(x, y, th.cos(), th.sin(), 1.85, 0.75, [45.0, 51.0], [0.0, 6.0]);
                assert!(!near, "SAT overlap far from any sampled point: {x} {y} {th}");
            }
        }
    }

    #[test]
    fn default_layout_matches_spec() {
        let l = Layout::new(&EngineConfig::default());
        assert_eq!(l.box_x, [45.0, 51.0]);
        assert_eq!(l.box_y, [0.0, 6.0]);
        assert_eq!(l.stop_region[0], [40.0, 45.0]);
        assert_eq!(l.stop_region[1], [-5.0, 0.0]);
        assert_eq!(l.stop_point, [42.5, -2.5]);
        assert_eq!(l.lane_centre_lat(Road::Main, 0), 1.5);
        assert_eq!(l.lane_centre_lat(Road::Main, 1), 4.5);
        // Cross road lane 0 (right lane when driving +y) is at x = 49.5.
        assert_eq!(
            Layout::to_world(Road::Cross, 0.0, l.lane_centre_lat(Road::Cross, 0)).0,
            49.5
        );
        assert_eq!(
            Layout::to_world(Road::Cross, 0.0, l.lane_centre_lat(Road::Cross, 1)).0,
            46.5
        );
        assert_eq!(l.centre_offset, 1.25);
    }
}
