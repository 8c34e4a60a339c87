//! The vehicle model (SPEC section 2): a kinematic bicycle with the rear axle as reference.
//!
//! State (p_x, p_y, theta, v, psi); control (a, psi_dot):
//! p_x' = v cos theta, p_y' = v sin theta, theta' = v tan(psi) / L, v' = a, psi' = psi_dot,
//! integrated by explicit Euler on the pre-step state, with v clamped to [0, v_max] (no
//! reverse) and |psi| <= psi_max. The world step calls `euler_step` inside its lane loops,
//! where it inlines and vectorises.

use crate::math::simd::F8;
use crate::math::{clamp, clamp8, sin_cos, tan};

/// A vehicle's physical state: rear axle (m), heading (rad), speed (m/s), steering (rad).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub px: f32,
    pub py: f32,
    pub theta: f32,
    pub v: f32,
    pub psi: f32,
}

/// Model constants for one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Model {
    pub dt: f32,
    pub wheelbase: f32,
    pub v_max: f32,
    pub psi_max: f32,
}

/// One explicit Euler step; `(cos theta, sin theta)` of the pre-step heading is passed in
/// because the world step already has it.
#[inline(always)]
pub fn euler_step(x: Pose, cos_theta: f32, sin_theta: f32, a: f32, psi_dot: f32, m: &Model) -> Pose {
    Pose {
        px: x.px + x.v * cos_theta * m.dt,
        py: x.py + x.v * sin_theta * m.dt,
        theta: x.theta + x.v * tan(x.psi) / m.wheelbase * m.dt,
        v: clamp(x.v + a * m.dt, 0.0, m.v_max),
        psi: clamp(x.psi + psi_dot * m.dt, -m.psi_max, m.psi_max),
    }
}

/// A pose on eight lanes (one vehicle slot of a chunk).
#[derive(Clone, Copy, Debug)]
pub struct Pose8 {
    pub px: F8,
    pub py: F8,
    pub theta: F8,
    pub v: F8,
    pub psi: F8,
}

/// `euler_step` on eight lanes, with a per-lane `dt` (zero freezes a lane) and the heading's
/// sine and cosine and tan(psi) given (`tan8(x.psi)` or a value with its bits: the world
/// passes the ones it caches, recomputed when theta or psi last changed): the same operations
/// in the same order, so each lane is bitwise equal to the scalar step.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
pub fn euler_step8(
    x: Pose8,
    cos_theta: F8,
    sin_theta: F8,
    tan_psi: F8,
    a: F8,
    psi_dot: F8,
    dt: F8,
    m: &Model,
) -> Pose8 {
    Pose8 {
        px: x.px + x.v * cos_theta * dt,
        py: x.py + x.v * sin_theta * dt,
        theta: x.theta + x.v * tan_psi / m.wheelbase * dt,
        v: clamp8(x.v + a * dt, 0.0, m.v_max),
        psi: clamp8(x.psi + psi_dot * dt, -m.psi_max, m.psi_max),
    }
}

/// Convenience: one step computing the heading's sine and cosine itself.
pub fn step(x: Pose, a: f32, psi_dot: f32, m: &Model) -> Pose {
    let (s, c) = sin_cos(x.theta);
    euler_step(x, c, s, a, psi_dot, m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::tan8;

    /// Closed form for constant speed and steering: a circle of radius L / tan(psi).
    fn arc(x0: Pose, t: f64, l: f64) -> (f64, f64, f64) {
        let (v, psi, th) = (x0.v as f64, x0.psi as f64, x0.theta as f64);
        let k = psi.tan() / l;
        let th_t = th + v * k * t;
        (
            x0.px as f64 + (th_t.sin() - th.sin()) / k,
            x0.py as f64 - (th_t.cos() - th.cos()) / k,
            th_t,
        )
    }

    #[test]
    fn euler_converges_to_the_closed_form_arc_at_first_order() {
        let x0 = Pose {
            px: 3.0,
            py: -1.0,
            theta: 0.3,
            v: 8.0,
            psi: 0.2,
        };
        let l = 2.5;
        let t_end = 2.0;
        let mut errors = Vec::new();
        for dt in [0.01f32, 0.001] {
            let m = Model {
                dt,
                wheelbase: l,
                v_max: 15.0,
                psi_max: 0.5,
            };
            let mut x = x0;
            let n = (t_end / dt as f64).round() as usize;
            for _ in 0..n {
                x = step(x, 0.0, 0.0, &m);
            }
            let (ex, ey, et) = arc(x0, t_end, l as f64);
            let err = ((x.px as f64 - ex).powi(2) + (x.py as f64 - ey).powi(2)).sqrt();
            assert!(
                (x.theta as f64 - et).abs() < 1e-3,
                "heading {} vs {}",
                x.theta,
                et
            );
            errors.push(err);
        }
        // First order: ten times smaller step, about ten times smaller error.
        assert!(errors[0] < 0.1, "{errors:?}");
        let ratio = errors[0] / errors[1];
        assert!((6.0..14.0).contains(&ratio), "ratio {ratio}, errors {errors:?}");
    }

    #[test]
    fn speed_and_steering_are_clamped() {
        let m = Model {
            dt: 0.1,
            wheelbase: 2.5,
            v_max: 15.0,
            psi_max: 0.5,
        };
        let x = Pose {
            px: 0.0,
            py: 0.0,
            theta: 0.0,
            v: 0.05,
            psi: 0.45,
        };
        let y = step(x, -2.0, 1.0, &m);
        assert_eq!(y.v, 0.0, "no reverse");
        assert_eq!(y.psi, 0.5);
        let z = step(Pose { v: 14.9, ..x }, 2.0, -1.0, &m);
        assert_eq!(z.v, 15.0);
        assert!((z.psi - 0.35).abs() < 1e-6);
        // Pre-step state: the position moves with the old speed and heading.
        assert!((z.px - 1.49).abs() < 1e-5);
    }

    #[test]
    fn eight_lane_step_equals_the_scalar_step_bitwise() {
        let m = Model {
            dt: 0.1,
            wheelbase: 2.5,
            v_max: 15.0,
            psi_max: 0.5,
        };
        let lanes = |f: fn(usize) -> f32| F8(std::array::from_fn(f));
        let x = Pose8 {
            px: lanes(|l| l as f32 * 3.1 - 7.0),
            py: lanes(|l| 1.5 - l as f32 * 0.7),
            theta: lanes(|l| l as f32 * 0.9 - 3.0),
            v: lanes(|l| l as f32 * 2.3),
            psi: lanes(|l| l as f32 * 0.13 - 0.5),
        };
        let (a, sr) = (lanes(|l| l as f32 * 0.6 - 2.0), lanes(|l| 1.0 - l as f32 * 0.3));
        let dt = lanes(|l| if l == 3 { 0.0 } else { 0.1 });
        let (s8, c8) = crate::math::sin_cos8(x.theta);
        let y = euler_step8(x, c8, s8, tan8(x.psi), a, sr, dt, &m);
        for l in 0..crate::LANES {
            let p = Pose {
                px: x.px.0[l],
                py: x.py.0[l],
                theta: x.theta.0[l],
                v: x.v.0[l],
                psi: x.psi.0[l],
            };
            let (s, c) = sin_cos(p.theta);
            let z = euler_step(p, c, s, a.0[l], sr.0[l], &Model { dt: dt.0[l], ..m });
            let got = [y.px, y.py, y.theta, y.v, y.psi].map(|f| f.0[l].to_bits());
            assert_eq!(
                got,
                [z.px, z.py, z.theta, z.v, z.psi].map(f32::to_bits),
                "lane {l}"
            );
        }
    }
}
