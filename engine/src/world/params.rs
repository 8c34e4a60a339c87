//! `Params`: the step's constants derived once from an `EngineConfig` (units resolved, the
//! reward weights in `REWARD_TERMS` order, the derived scales of the features).

use super::chunk;
use crate::config::EngineConfig;
use crate::layout::Layout;

/// Derived constants of the step, computed once from the config.
#[derive(Clone, Debug)]
pub struct Params {
    pub cfg: EngineConfig,
    pub layout: Layout,
    pub dt: f32,
    pub model: crate::dynamics::Model,
    pub max_ticks: u32,
    pub speed_limit: f32,
    pub v_max: f32,
    pub psi_max: f32,
    pub psi_dot_max: f32,
    pub accel_min: f32,
    pub accel_max: f32,
    pub wheelbase: f32,
    pub length: f32,
    pub stop_speed: f32,
    pub idm_a: f32,
    pub idm_b: f32,
    pub max_brake: f32,
    pub min_gap: f32,
    pub time_headway: f32,
    pub follow_band: f32,
    pub lateral_gain: f32,
    pub heading_gain: f32,
    pub steer_gain: f32,
    /// Reward weights in `REWARD_TERMS` order.
    pub weights: [f32; chunk::N_TERMS],
    pub stop_bonus: f32,
    pub exit_bonus: f32,
    pub violation_penalty: f32,
    pub collision_penalty: f32,
    pub off_road_penalty: f32,
    pub horizon: f32,
    pub waited_scale: f32,
    /// v_max tan(psi_max) / L, rad/s: the yaw-rate feature's scale.
    pub max_yaw_rate: f32,
}

impl Params {
    pub fn new(cfg: &EngineConfig) -> Params {
        let v = &cfg.vehicle;
        let t = &cfg.traffic;
        let r = &cfg.reward;
        Params {
            cfg: cfg.clone(),
            layout: Layout::new(cfg),
            dt: cfg.time.dt,
            model: crate::dynamics::Model {
                dt: cfg.time.dt,
                wheelbase: v.wheelbase,
                v_max: v.v_max,
                psi_max: v.psi_max,
            },
            max_ticks: cfg.max_ticks(),
            speed_limit: cfg.road.speed_limit,
            v_max: v.v_max,
            psi_max: v.psi_max,
            psi_dot_max: v.psi_dot_max,
            accel_min: v.accel_min,
            accel_max: v.accel_max,
            wheelbase: v.wheelbase,
            length: v.length,
            stop_speed: v.stop_speed,
            idm_a: t.preferred_accel,
            idm_b: t.comfortable_decel,
            max_brake: t.max_brake,
            min_gap: t.min_gap,
            time_headway: t.time_headway,
            follow_band: t.follow_band,
            lateral_gain: t.lateral_gain,
            heading_gain: t.heading_gain,
            steer_gain: t.steer_gain,
            weights: [
                r.w_lateral,
                r.w_heading,
                r.w_speed,
                r.w_overspeed,
                r.w_accel,
                r.w_jerk,
                r.w_steer_rate,
                r.w_steer_accel,
                r.w_lateral_accel,
            ],
            stop_bonus: r.stop_bonus,
            exit_bonus: r.exit_bonus,
            violation_penalty: r.violation_penalty,
            collision_penalty: r.collision_penalty,
            off_road_penalty: r.off_road_penalty,
            horizon: cfg.features.horizon,
            waited_scale: cfg.features.waited_scale,
            max_yaw_rate: v.v_max * v.psi_max.tan() / v.wheelbase,
        }
    }
}
