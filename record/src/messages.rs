//! The per-tick messages' JSON, written by hand (the same bytes `serde_json` writes: see
//! the module docs of `record` for why), and the constant text they share.

use super::*;

/// The constant text of the per-tick messages (field names and vocabularies, escaped once).
pub(super) struct Text {
    pub(super) transforms: scene::TransformsText,
    /// Per predicate (`Predicate::ALL` order): `"name":false` and `"name":true`.
    pub(super) preds: Vec<[String; 2]>,
    /// The `{name: bool}` objects of the masks seen so far (an episode sees a few dozen).
    pub(super) pred_objects: RefCell<Vec<(u32, Box<[u8]>)>>,
    /// Per reward term: `"name":`.
    pub(super) terms: Vec<String>,
}

impl Text {
    pub(super) fn new() -> Text {
        let preds = Predicate::ALL
            .iter()
            .map(|p| [false, true].map(|b| format!("{}{b}", json::key(p.name()))))
            .collect();
        Text {
            transforms: scene::TransformsText::new(),
            preds,
            pred_objects: RefCell::new(Vec::new()),
            terms: REWARD_TERMS.iter().map(|t| json::key(t)).collect(),
        }
    }
}

/// The fields every per-tick message starts with: `{"tick":T,"time_s":S` (written once per
/// tick and copied into each message).
pub(super) fn write_tick(out: &mut Vec<u8>, tick: u32, time_s: f32) {
    json::raw(out, "{\"tick\":");
    json::uint(out, u64::from(tick));
    json::raw(out, ",\"time_s\":");
    json::f32(out, time_s);
}

/// Masks whose predicate objects `Text` keeps.
pub(super) const PRED_OBJECTS: usize = 64;

/// A predicate mask as `{name: bool}` in `Predicate::ALL` order.
pub(super) fn write_preds(out: &mut Vec<u8>, text: &Text, mask: u32) {
    let mut known = text.pred_objects.borrow_mut();
    if let Some((_, object)) = known.iter().find(|(m, _)| *m == mask) {
        out.extend_from_slice(object);
        return;
    }
    let start = out.len();
    out.push(b'{');
    for (i, (p, kv)) in Predicate::ALL.iter().zip(&text.preds).enumerate() {
        if i > 0 {
            out.push(b',');
        }
        json::raw(out, &kv[usize::from(p.holds(mask))]);
    }
    out.push(b'}');
    if known.len() < PRED_OBJECTS {
        known.push((mask, out[start..].into()));
    }
}

/// `/ego/state` (`tamp.EgoState`).
pub(super) fn write_ego(out: &mut Vec<u8>, world: usize, s: &WorldStatus, head: &[u8], v: &VehicleView) {
    out.extend_from_slice(head);
    json::raw(out, ",\"world\":");
    json::uint(out, world as u64);
    json::raw(out, ",\"world_index\":");
    json::uint(out, s.world_index);
    write_floats(
        out,
        &[
            (",\"x\":", v.px),
            (",\"y\":", v.py),
            (",\"theta\":", v.theta),
            (",\"v\":", v.v),
            (",\"psi\":", v.psi),
            (",\"cx\":", v.cx),
            (",\"cy\":", v.cy),
        ],
    );
    json::raw(out, ",\"lane\":");
    json::uint(out, u64::from(v.lane));
    write_floats(
        out,
        &[
            (",\"v_ref\":", s.v_ref),
            (",\"a\":", v.acc),
            (",\"psi_dot\":", v.steer_rate),
            (",\"reward\":", s.last_reward),
            (",\"episode_return\":", s.episode_return),
        ],
    );
    json::raw(out, ",\"done\":");
    json::boolean(out, s.done);
    json::raw(out, ",\"reason\":");
    json::string(out, s.reason.name());
    out.push(b'}');
}

/// `,"key":value` for each (`,"key":`, value) pair.
pub(super) fn write_floats(out: &mut Vec<u8>, fields: &[(&str, f32)]) {
    for &(key, value) in fields {
        json::raw(out, key);
        json::f32(out, value);
    }
}

/// The start of the `i`-th vehicle of a list: `{"slot":N,"kind":"..."` (after a comma but for
/// the first).
pub(super) fn write_vehicle_id(out: &mut Vec<u8>, i: usize, v: &VehicleView) {
    if i > 0 {
        out.push(b',');
    }
    json::raw(out, "{\"slot\":");
    json::uint(out, v.slot as u64);
    json::raw(out, ",\"kind\":");
    json::string(out, scene::kind_name(v.kind));
}

/// `/vehicles` (`tamp.Vehicles`): every vehicle's slot, kind, footprint centre, heading, speed.
pub(super) fn write_vehicle_states(out: &mut Vec<u8>, head: &[u8], vehicles: &[VehicleView]) {
    out.extend_from_slice(head);
    json::raw(out, ",\"vehicles\":[");
    for (i, v) in vehicles.iter().enumerate() {
        write_vehicle_id(out, i, v);
        write_floats(
            out,
            &[
                (",\"cx\":", v.cx),
                (",\"cy\":", v.cy),
                (",\"theta\":", v.theta),
                (",\"v\":", v.v),
            ],
        );
        out.push(b'}');
    }
    json::raw(out, "]}");
}

/// `/predicates` (`tamp.Predicates`): the ego's predicates, and every other vehicle's.
pub(super) fn write_predicates(
    out: &mut Vec<u8>,
    text: &Text,
    head: &[u8],
    ego_mask: u32,
    vehicles: &[VehicleView],
) {
    out.extend_from_slice(head);
    json::raw(out, ",\"ego\":");
    write_preds(out, text, ego_mask);
    json::raw(out, ",\"vehicles\":[");
    for (i, v) in vehicles.iter().filter(|v| v.slot != 0).enumerate() {
        write_vehicle_id(out, i, v);
        json::raw(out, ",\"predicates\":");
        write_preds(out, text, v.mask);
        out.push(b'}');
    }
    json::raw(out, "]}");
}

/// `/ltl` (`tamp.Monitors`): each global rule's state and verdict, and the running option's.
pub(super) fn write_monitors(
    out: &mut Vec<u8>,
    batch: &WorldBatch,
    world: usize,
    head: &[u8],
    running_option: Option<&str>,
) {
    let states = batch.monitor_states(world);
    out.extend_from_slice(head);
    json::raw(out, ",\"rules\":[");
    for (i, table) in batch.rules().global.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        json::raw(out, "{\"index\":");
        json::uint(out, i as u64);
        json::raw(out, ",\"state\":");
        json::uint(out, u64::from(states[i]));
        json::raw(out, ",\"verdict\":");
        json::string(out, table.verdict(states[i]).as_str());
        out.push(b'}');
    }
    json::raw(out, "],\"option\":");
    match running_option {
        Some(name) => {
            json::raw(out, "{\"option\":");
            json::string(out, name);
            json::raw(out, ",\"state\":");
            json::uint(out, u64::from(states[MAX_MONITORS - 1]));
            json::raw(out, ",\"violated\":");
            json::boolean(out, batch.option_violated(world));
            out.push(b'}');
        }
        None => json::raw(out, "null"),
    }
    out.push(b'}');
}

/// `/reward` (`tamp.Reward`): the terms unweighted and as -w t^2, the step reward, the return.
pub(super) fn write_reward(
    out: &mut Vec<u8>,
    text: &Text,
    batch: &WorldBatch,
    world: usize,
    s: &WorldStatus,
    head: &[u8],
) {
    let terms = batch.reward_terms(world);
    let w = &batch.params().weights;
    out.extend_from_slice(head);
    for (field, weighted) in [(",\"terms\":{", false), ("},\"weighted\":{", true)] {
        json::raw(out, field);
        for (i, key) in text.terms.iter().enumerate() {
            if i > 0 {
                out.push(b',');
            }
            json::raw(out, key);
            let t = terms[i];
            json::f32(out, if weighted { -w[i] * t * t } else { t });
        }
    }
    json::raw(out, "},\"reward\":");
    json::f32(out, s.last_reward);
    json::raw(out, ",\"episode_return\":");
    json::f32(out, s.episode_return);
    out.push(b'}');
}

/// `/option` (`tamp.Option`): the running option and its ticks.
pub(super) fn write_option(out: &mut Vec<u8>, head: &[u8], running_option: Option<&str>, option_ticks: u32) {
    out.extend_from_slice(head);
    json::raw(out, ",\"option\":");
    match running_option {
        Some(name) => json::string(out, name),
        None => json::raw(out, "null"),
    }
    json::raw(out, ",\"option_ticks\":");
    json::uint(out, u64::from(option_ticks));
    out.push(b'}');
}
