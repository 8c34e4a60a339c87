//! JSON schemas of the recording's own (non-Foxglove) channels, built from the engine's
//! vocabularies (`Predicate::ALL`, `REWARD_TERMS`) so they cannot drift from the messages.

use serde_json::{Value, json};
use tamp_engine::Predicate;
use tamp_engine::world::REWARD_TERMS;

pub struct Schemas {
    pub layout: Value,
    pub info: Value,
    pub ego: Value,
    pub predicates: Value,
    pub monitors: Value,
    pub reward: Value,
    pub option: Value,
    pub tree: Value,
}

fn object(title: &str, description: &str, props: Value) -> Value {
    let required: Vec<String> = props
        .as_object()
        .map(|m| m.keys().cloned().collect())
        .unwrap_or_default();
    json!({
        "$schema": "http://json-schema.org/draft-07/schema#",
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": required,
    })
}

fn num() -> Value {
    json!({"type": "number"})
}

fn num_or_null() -> Value {
    json!({"type": ["number", "null"]})
}

fn int() -> Value {
    json!({"type": "integer", "minimum": 0})
}

fn pair() -> Value {
    json!({"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2})
}

fn predicates() -> Value {
    let mut props = serde_json::Map::new();
    for p in Predicate::ALL {
        props.insert(p.name().into(), json!({"type": "boolean"}));
    }
    let names: Vec<&str> = Predicate::ALL.iter().map(|p| p.name()).collect();
    json!({"type": "object", "properties": props, "required": names, "additionalProperties": false})
}

fn terms(description: &str) -> Value {
    let mut props = serde_json::Map::new();
    for t in REWARD_TERMS {
        props.insert(t.into(), num_or_null());
    }
    json!({"type": "object", "description": description, "properties": props, "required": REWARD_TERMS})
}

pub fn all() -> Schemas {
    let tick = json!({"type": "integer", "minimum": 0, "description": "ticks since reset"});
    let time = json!({"type": "number", "description": "simulated time, s"});
    Schemas {
        layout: object(
            "tamp.Layout",
            "Road geometry and run constants (metres, seconds)",
            json!({
                "dt": num(), "lane_width": num(), "box_x": pair(), "box_y": pair(),
                "section": {"type": "array", "items": pair(), "description": "per road (main, cross): section along s"},
                "surface_lat": {"type": "array", "items": pair()},
                "stop_region": {"type": "array", "items": pair()},
                "stop_point": pair(),
                "vehicle_length": num(), "vehicle_width": num(), "speed_limit": num(),
                "seed": int(), "worlds": int(),
                "rules": {"type": "array", "items": {"type": "string"}},
                "predicates": {"type": "array", "items": {"type": "string"}},
                "reward_terms": {"type": "array", "items": {"type": "string"}},
            }),
        ),
        info: json!({
            "$schema": "http://json-schema.org/draft-07/schema#",
            "title": "tamp.RunInfo",
            "description": "Free-form run information (scenario, seed, command)",
            "type": "object",
            "additionalProperties": {"type": "string"},
        }),
        ego: object(
            "tamp.EgoState",
            "The ego's state, last control and episode status",
            json!({
                "tick": tick, "time_s": time,
                "world": int(), "world_index": int(),
                "x": {"type": "number", "description": "rear axle x, m"},
                "y": {"type": "number", "description": "rear axle y, m"},
                "theta": {"type": "number", "description": "heading, rad"},
                "v": {"type": "number", "description": "speed, m/s"},
                "psi": {"type": "number", "description": "steering angle, rad"},
                "cx": {"type": "number", "description": "footprint centre x, m"},
                "cy": {"type": "number", "description": "footprint centre y, m"},
                "lane": int(),
                "v_ref": {"type": "number", "description": "reference speed, m/s"},
                "a": {"type": "number", "description": "last control: acceleration, m/s^2"},
                "psi_dot": {"type": "number", "description": "last control: steering rate, rad/s"},
                "reward": num_or_null(), "episode_return": num_or_null(),
                "done": {"type": "boolean"},
                "reason": {"type": "string", "enum": ["running", "goal", "collision", "violation", "off_road", "timeout"]},
            }),
        ),
        predicates: object(
            "tamp.Predicates",
            "Every predicate of every vehicle (Predicate::ALL)",
            json!({
                "tick": tick, "time_s": time,
                "ego": predicates(),
                "vehicles": {"type": "array", "items": {
                    "type": "object",
                    "properties": {
                        "slot": int(),
                        "kind": {"type": "string", "enum": ["ego", "traffic", "parked"]},
                        "predicates": predicates(),
                    },
                    "required": ["slot", "kind", "predicates"],
                }},
            }),
        ),
        monitors: object(
            "tamp.Monitors",
            "Monitor state and three-valued verdict of each global LTL rule, and the running option's formula",
            json!({
                "tick": tick, "time_s": time,
                "rules": {"type": "array", "items": {
                    "type": "object",
                    "properties": {
                        "index": int(), "formula": {"type": "string"}, "state": int(),
                        "verdict": {"type": "string", "enum": ["accept", "reject", "undecided"]},
                    },
                    "required": ["index", "formula", "state", "verdict"],
                }},
                "option": {"oneOf": [{"type": "null"}, {
                    "type": "object",
                    "properties": {"option": {"type": "string"}, "state": int(), "violated": {"type": "boolean"}},
                    "required": ["option", "state", "violated"],
                }]},
            }),
        ),
        reward: object(
            "tamp.Reward",
            "Reward terms of the last step (unweighted and as -w*t^2), the step reward and the return",
            json!({
                "tick": tick, "time_s": time,
                "terms": terms("unweighted terms"),
                "weighted": terms("contributions -w * t^2"),
                "reward": num_or_null(), "episode_return": num_or_null(),
            }),
        ),
        option: object(
            "tamp.Option",
            "The running option",
            json!({
                "tick": tick, "time_s": time,
                "option": {"type": ["string", "null"]},
                "option_ticks": int(),
            }),
        ),
        tree: object(
            "tamp.SearchTree",
            "One planning step's search tree (root first) and the chosen path (node ids)",
            json!({
                "step": int(), "time_s": time,
                "nodes": {"type": "array", "items": {
                    "type": "object",
                    "properties": {
                        "id": int(),
                        "parent": {"type": ["integer", "null"], "minimum": 0},
                        "option": {"type": "string"},
                        "visits": int(),
                        "value": num_or_null(),
                        "terminal": {"type": ["string", "null"], "description": "collision, violation, goal, ..."},
                    },
                    "required": ["id", "parent", "option", "visits", "value", "terminal"],
                }},
                "chosen_path": {"type": "array", "items": int()},
            }),
        ),
    }
}
