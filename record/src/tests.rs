//! The recorder's unit tests (the file format, the hand-written JSON, the writer modes).

//! The hand-written per-tick messages against their `serde` definitions (the messages as
//! `serde_json` wrote them before): byte for byte, every tick of several episodes.

use super::*;
use serde::ser::SerializeMap;
use std::sync::Arc;
use tamp_engine::{AutoReset, EngineConfig, ScenarioSet, TrafficScenario};

/// A predicate mask as `{name: bool}` in `Predicate::ALL` order.
struct Preds(u32);

impl Serialize for Preds {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(Predicate::ALL.len()))?;
        for p in Predicate::ALL {
            m.serialize_entry(p.name(), &p.holds(self.0))?;
        }
        m.end()
    }
}

/// Reward terms as `{name: value}` in `REWARD_TERMS` order.
struct Terms<'a>(&'a [f32]);

impl Serialize for Terms<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(REWARD_TERMS.len()))?;
        for (name, v) in REWARD_TERMS.iter().zip(self.0) {
            m.serialize_entry(name, &F(*v))?;
        }
        m.end()
    }
}

#[derive(Serialize)]
struct EgoMsg {
    tick: u32,
    time_s: f32,
    world: usize,
    world_index: u64,
    x: f32,
    y: f32,
    theta: f32,
    v: f32,
    psi: f32,
    cx: f32,
    cy: f32,
    lane: u8,
    v_ref: f32,
    a: f32,
    psi_dot: f32,
    reward: F,
    episode_return: F,
    done: bool,
    reason: &'static str,
}

#[derive(Serialize)]
struct VehicleState {
    slot: usize,
    kind: &'static str,
    cx: f32,
    cy: f32,
    theta: f32,
    v: f32,
}

#[derive(Serialize)]
struct VehiclesMsg {
    tick: u32,
    time_s: f32,
    vehicles: Vec<VehicleState>,
}

#[derive(Serialize)]
struct VehiclePreds {
    slot: usize,
    kind: &'static str,
    predicates: Preds,
}

#[derive(Serialize)]
struct PredicatesMsg {
    tick: u32,
    time_s: f32,
    ego: Preds,
    vehicles: Vec<VehiclePreds>,
}

#[derive(Serialize)]
struct RuleMsg {
    index: usize,
    state: u8,
    verdict: &'static str,
}

#[derive(Serialize)]
struct OptionMonitorMsg<'a> {
    option: &'a str,
    state: u8,
    violated: bool,
}

#[derive(Serialize)]
struct MonitorsMsg<'a> {
    tick: u32,
    time_s: f32,
    rules: Vec<RuleMsg>,
    option: Option<OptionMonitorMsg<'a>>,
}

#[derive(Serialize)]
struct RewardMsg<'a> {
    tick: u32,
    time_s: f32,
    terms: Terms<'a>,
    weighted: Terms<'a>,
    reward: F,
    episode_return: F,
}

#[derive(Serialize)]
struct OptionMsg<'a> {
    tick: u32,
    time_s: f32,
    option: Option<&'a str>,
    option_ticks: u32,
}

/// The messages of one tick as `serde_json` writes the reference structs.
fn reference(batch: &WorldBatch, world: usize, running_option: Option<&str>) -> Vec<Vec<u8>> {
    let s = batch.status(world);
    let time_s = s.tick as f32 * batch.params().dt;
    let t = scene::Time::from_ns(u64::from(s.tick) * 100_000_000);
    let p = batch.params();
    let mut out = vec![serde_json::to_vec(&scene::vehicle_transforms(t, batch.vehicles(world))).unwrap()];
    let mut vehicles = Vec::new();
    let mut states = Vec::new();
    let mut ego_mask = 0;
    for v in batch.vehicles(world) {
        if v.slot == 0 {
            ego_mask = v.mask;
            out.push(
                serde_json::to_vec(&EgoMsg {
                    tick: s.tick,
                    time_s,
                    world,
                    world_index: s.world_index,
                    x: v.px,
                    y: v.py,
                    theta: v.theta,
                    v: v.v,
                    psi: v.psi,
                    cx: v.cx,
                    cy: v.cy,
                    lane: v.lane,
                    v_ref: s.v_ref,
                    a: v.acc,
                    psi_dot: v.steer_rate,
                    reward: F(s.last_reward),
                    episode_return: F(s.episode_return),
                    done: s.done,
                    reason: s.reason.name(),
                })
                .unwrap(),
            );
        }
        states.push(VehicleState {
            slot: v.slot,
            kind: scene::kind_name(v.kind),
            cx: v.cx,
            cy: v.cy,
            theta: v.theta,
            v: v.v,
        });
        if v.slot != 0 {
            vehicles.push(VehiclePreds {
                slot: v.slot,
                kind: scene::kind_name(v.kind),
                predicates: Preds(v.mask),
            });
        }
    }
    out.push(
        serde_json::to_vec(&VehiclesMsg {
            tick: s.tick,
            time_s,
            vehicles: states,
        })
        .unwrap(),
    );
    out.push(
        serde_json::to_vec(&PredicatesMsg {
            tick: s.tick,
            time_s,
            ego: Preds(ego_mask),
            vehicles,
        })
        .unwrap(),
    );
    let states = batch.monitor_states(world);
    let rules = batch
        .rules()
        .global
        .iter()
        .enumerate()
        .map(|(i, table)| RuleMsg {
            index: i,
            state: states[i],
            verdict: table.verdict(states[i]).as_str(),
        })
        .collect();
    let option = running_option.map(|name| OptionMonitorMsg {
        option: name,
        state: states[MAX_MONITORS - 1],
        violated: batch.option_violated(world),
    });
    out.push(
        serde_json::to_vec(&MonitorsMsg {
            tick: s.tick,
            time_s,
            rules,
            option,
        })
        .unwrap(),
    );
    let terms = batch.reward_terms(world);
    let mut weighted = [0.0f32; REWARD_TERMS.len()];
    for (i, w) in weighted.iter_mut().enumerate() {
        *w = -p.weights[i] * terms[i] * terms[i];
    }
    out.push(
        serde_json::to_vec(&RewardMsg {
            tick: s.tick,
            time_s,
            terms: Terms(&terms),
            weighted: Terms(&weighted),
            reward: F(s.last_reward),
            episode_return: F(s.episode_return),
        })
        .unwrap(),
    );
    out.push(
        serde_json::to_vec(&OptionMsg {
            tick: s.tick,
            time_s,
            option: running_option,
            option_ticks: batch.option_ticks(world),
        })
        .unwrap(),
    );
    out
}

/// The same messages from the hand-written writers `record_tick` uses.
fn written(text: &Text, batch: &WorldBatch, world: usize, running_option: Option<&str>) -> Vec<Vec<u8>> {
    let s = batch.status(world);
    let time_s = s.tick as f32 * batch.params().dt;
    let t = scene::Time::from_ns(u64::from(s.tick) * 100_000_000);
    let views: Vec<VehicleView> = batch.vehicles(world).collect();
    let mut head = Vec::new();
    write_tick(&mut head, s.tick, time_s);
    let mut out = vec![Vec::new()];
    scene::write_vehicle_transforms(&mut out[0], &text.transforms, t, views.iter().copied());
    let ego = views.iter().find(|v| v.slot == 0);
    if let Some(ego) = ego {
        let mut m = Vec::new();
        write_ego(&mut m, world, &s, &head, ego);
        out.push(m);
    }
    let mut m = Vec::new();
    write_vehicle_states(&mut m, &head, &views);
    out.push(m);
    let mut m = Vec::new();
    write_predicates(&mut m, text, &head, ego.map_or(0, |v| v.mask), &views);
    out.push(m);
    let mut m = Vec::new();
    write_monitors(&mut m, batch, world, &head, running_option);
    out.push(m);
    let mut m = Vec::new();
    write_reward(&mut m, text, batch, world, &s, &head);
    out.push(m);
    let mut m = Vec::new();
    write_option(&mut m, &head, running_option, batch.option_ticks(world));
    out.push(m);
    out
}

#[test]
fn hand_written_messages_are_the_serde_messages() {
    let cfg = EngineConfig::default();
    let set = ScenarioSet::default();
    let mut compared = 0;
    for (scenario, seed) in [("stopped-car", 3), ("no-stopped-car", 2), ("full-task", 5)] {
        let sc = Arc::new(TrafficScenario::new(set.get(scenario).unwrap().clone()));
        let mut batch = WorldBatch::new(&cfg, sc, 9, seed, AutoReset::Disabled).unwrap();
        let text = Text::new();
        for tick in 0..cfg.max_ticks() {
            for world in [0, 4, 8] {
                let option = (tick % 3 == 0).then_some("default");
                let (a, b) = (
                    reference(&batch, world, option),
                    written(&text, &batch, world, option),
                );
                assert_eq!(a.len(), b.len());
                for (a, b) in a.iter().zip(&b) {
                    assert_eq!(
                        String::from_utf8_lossy(a),
                        String::from_utf8_lossy(b),
                        "{scenario} world {world} tick {tick}"
                    );
                    compared += 1;
                }
            }
            if (0..batch.len()).all(|w| batch.status(w).done) {
                break;
            }
            batch.step(None);
        }
    }
    assert!(compared > 1000, "{compared} messages compared");
}

#[test]
fn writer_modes_parse_and_a_typo_is_an_error() {
    assert_eq!(WriterMode::parse("").unwrap(), WriterMode::Auto);
    assert_eq!(WriterMode::parse("auto").unwrap(), WriterMode::Auto);
    assert_eq!(WriterMode::parse("thread").unwrap(), WriterMode::Thread);
    assert_eq!(WriterMode::parse("inline").unwrap(), WriterMode::Inline);
    let e = WriterMode::parse("inlin").unwrap_err().to_string();
    assert!(
        e.contains("TAMP_RECORD_WRITER=\"inlin\"") && e.contains("inline"),
        "{e}"
    );
}

#[test]
fn the_embedded_foxglove_schemas_are_the_official_documents() {
    for (text, compact, title) in [
        (
            SCENE_UPDATE_SCHEMA,
            &SCENE_UPDATE_COMPACT[..],
            "foxglove.SceneUpdate",
        ),
        (
            FRAME_TRANSFORMS_SCHEMA,
            &FRAME_TRANSFORMS_COMPACT[..],
            "foxglove.FrameTransforms",
        ),
    ] {
        let official: serde_json::Value = serde_json::from_str(text).unwrap();
        let parsed: serde_json::Value = serde_json::from_slice(compact).unwrap();
        assert_eq!(official, parsed);
        assert_eq!(official["title"], title);
        assert!(compact.len() < text.len() * 7 / 10, "{title}");
        assert!(!compact.contains(&b'\n'));
    }
}
