//! JSON schemas of the recording's own (non-Foxglove) channels, built from the engine's
//! vocabularies (`Predicate::ALL`, `REWARD_TERMS`) so they cannot drift from the messages.
//!
//! Written as JSON text directly (every recording embeds them, and building `serde_json::Value`
//! trees cost a short recording more than its messages); unit tests parse them.

use tamp_engine::Predicate;
use tamp_engine::world::REWARD_TERMS;

use super::json;

pub struct Schemas {
    pub layout: String,
    pub info: String,
    pub ego: String,
    pub vehicles: String,
    pub predicates: String,
    pub monitors: String,
    pub reward: String,
    pub option: String,
    pub tree: String,
}

/// `{"key": value, ...}` from (key, JSON text of the value) pairs, in order.
fn obj(fields: &[(&str, &str)]) -> String {
    let mut out = Vec::with_capacity(64 * fields.len());
    out.push(b'{');
    for (i, (k, v)) in fields.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        json::string(&mut out, k);
        out.push(b':');
        json::raw(&mut out, v);
    }
    out.push(b'}');
    String::from_utf8(out).expect("JSON text is UTF-8")
}

/// A JSON array of strings.
fn strings<'a>(items: impl IntoIterator<Item = &'a str>) -> String {
    let mut out = vec![b'['];
    for (i, s) in items.into_iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        json::string(&mut out, s);
    }
    out.push(b']');
    String::from_utf8(out).expect("JSON text is UTF-8")
}

fn text(s: &str) -> String {
    let mut out = Vec::with_capacity(s.len() + 2);
    json::string(&mut out, s);
    String::from_utf8(out).expect("JSON text is UTF-8")
}

const DRAFT_07: &str = r#""http://json-schema.org/draft-07/schema#""#;

/// A top-level object schema whose every property is required.
fn object(title: &str, description: &str, props: &[(&str, &str)]) -> String {
    obj(&[
        ("$schema", DRAFT_07),
        ("title", &text(title)),
        ("description", &text(description)),
        ("type", r#""object""#),
        ("properties", &obj(props)),
        ("required", &strings(props.iter().map(|(k, _)| *k))),
    ])
}

const NUM: &str = r#"{"type":"number"}"#;
const NUM_OR_NULL: &str = r#"{"type":["number","null"]}"#;
const INT: &str = r#"{"type":"integer","minimum":0}"#;
const BOOL: &str = r#"{"type":"boolean"}"#;
const STRING: &str = r#"{"type":"string"}"#;
const PAIR: &str = r#"{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2}"#;
const PAIRS: &str =
    r#"{"type":"array","items":{"type":"array","items":{"type":"number"},"minItems":2,"maxItems":2}}"#;
const STRINGS: &str = r#"{"type":"array","items":{"type":"string"}}"#;
const TICK: &str = r#"{"type":"integer","minimum":0,"description":"ticks since reset"}"#;
const TIME: &str = r#"{"type":"number","description":"simulated time, s"}"#;

fn described(kind: &str, description: &str) -> String {
    obj(&[("type", &text(kind)), ("description", &text(description))])
}

fn predicates() -> String {
    let props: Vec<(&str, &str)> = Predicate::ALL.iter().map(|p| (p.name(), BOOL)).collect();
    obj(&[
        ("type", r#""object""#),
        ("properties", &obj(&props)),
        ("required", &strings(Predicate::ALL.iter().map(|p| p.name()))),
        ("additionalProperties", "false"),
    ])
}

fn terms(description: &str) -> String {
    let props: Vec<(&str, &str)> = REWARD_TERMS.iter().map(|t| (*t, NUM_OR_NULL)).collect();
    obj(&[
        ("type", r#""object""#),
        ("description", &text(description)),
        ("properties", &obj(&props)),
        ("required", &strings(REWARD_TERMS.iter().copied())),
    ])
}

fn kind() -> String {
    obj(&[
        ("type", r#""string""#),
        ("enum", &strings(["ego", "traffic", "parked"])),
    ])
}

pub fn all() -> Schemas {
    let m = |d: &str| described("number", d);
    let preds = predicates();
    Schemas {
        layout: object(
            "tamp.Layout",
            "Road geometry and run constants (metres, seconds)",
            &[
                ("dt", NUM),
                ("lane_width", NUM),
                ("box_x", PAIR),
                ("box_y", PAIR),
                (
                    "section",
                    &obj(&[
                        ("type", r#""array""#),
                        ("items", PAIR),
                        ("description", r#""per road (main, cross): section along s""#),
                    ]),
                ),
                ("surface_lat", PAIRS),
                ("stop_region", PAIRS),
                ("stop_point", PAIR),
                ("vehicle_length", NUM),
                ("vehicle_width", NUM),
                ("speed_limit", NUM),
                ("seed", INT),
                ("worlds", INT),
                ("rules", STRINGS),
                ("predicates", STRINGS),
                ("reward_terms", STRINGS),
            ],
        ),
        info: obj(&[
            ("$schema", DRAFT_07),
            ("title", r#""tamp.RunInfo""#),
            (
                "description",
                r#""Free-form run information (scenario, seed, command)""#,
            ),
            ("type", r#""object""#),
            ("additionalProperties", STRING),
        ]),
        ego: object(
            "tamp.EgoState",
            "The ego's state, last control and episode status",
            &[
                ("tick", TICK),
                ("time_s", TIME),
                ("world", INT),
                ("world_index", INT),
                ("x", &m("rear axle x, m")),
                ("y", &m("rear axle y, m")),
                ("theta", &m("heading, rad")),
                ("v", &m("speed, m/s")),
                ("psi", &m("steering angle, rad")),
                ("cx", &m("footprint centre x, m")),
                ("cy", &m("footprint centre y, m")),
                ("lane", INT),
                ("v_ref", &m("reference speed, m/s")),
                ("a", &m("last control: acceleration, m/s^2")),
                ("psi_dot", &m("last control: steering rate, rad/s")),
                ("reward", NUM_OR_NULL),
                ("episode_return", NUM_OR_NULL),
                ("done", BOOL),
                (
                    "reason",
                    &obj(&[
                        ("type", r#""string""#),
                        (
                            "enum",
                            &strings(["running", "goal", "collision", "violation", "off_road", "timeout"]),
                        ),
                    ]),
                ),
            ],
        ),
        vehicles: object(
            "tamp.Vehicles",
            "Every vehicle (the ego too): slot, kind, footprint centre, heading and speed",
            &[
                ("tick", TICK),
                ("time_s", TIME),
                (
                    "vehicles",
                    &obj(&[
                        ("type", r#""array""#),
                        (
                            "items",
                            &obj(&[
                                ("type", r#""object""#),
                                (
                                    "properties",
                                    &obj(&[
                                        ("slot", INT),
                                        ("kind", &kind()),
                                        ("cx", &m("footprint centre x, m")),
                                        ("cy", &m("footprint centre y, m")),
                                        ("theta", &m("heading, rad")),
                                        ("v", &m("speed, m/s")),
                                    ]),
                                ),
                                ("required", &strings(["slot", "kind", "cx", "cy", "theta", "v"])),
                            ]),
                        ),
                    ]),
                ),
            ],
        ),
        predicates: object(
            "tamp.Predicates",
            "Every predicate (Predicate::ALL) of the ego and of every other vehicle",
            &[
                ("tick", TICK),
                ("time_s", TIME),
                ("ego", &preds),
                (
                    "vehicles",
                    &obj(&[
                        ("type", r#""array""#),
                        ("description", r#""the other vehicles (the ego's are under ego)""#),
                        (
                            "items",
                            &obj(&[
                                ("type", r#""object""#),
                                (
                                    "properties",
                                    &obj(&[("slot", INT), ("kind", &kind()), ("predicates", &preds)]),
                                ),
                                ("required", &strings(["slot", "kind", "predicates"])),
                            ]),
                        ),
                    ]),
                ),
            ],
        ),
        monitors: object(
            "tamp.Monitors",
            "Monitor state and three-valued verdict of each global LTL rule, and the running option's formula",
            &[
                ("tick", TICK),
                ("time_s", TIME),
                (
                    "rules",
                    &obj(&[
                        ("type", r#""array""#),
                        (
                            "items",
                            &obj(&[
                                ("type", r#""object""#),
                                (
                                    "properties",
                                    &obj(&[
                                        (
                                            "index",
                                            r#"{"type":"integer","minimum":0,"description":"the rule's formula is /world/layout rules[index]"}"#,
                                        ),
                                        ("state", INT),
                                        (
                                            "verdict",
                                            &obj(&[
                                                ("type", r#""string""#),
                                                ("enum", &strings(["accept", "reject", "undecided"])),
                                            ]),
                                        ),
                                    ]),
                                ),
                                ("required", &strings(["index", "state", "verdict"])),
                            ]),
                        ),
                    ]),
                ),
                (
                    "option",
                    &obj(&[(
                        "oneOf",
                        &format!(
                            "[{{\"type\":\"null\"}},{}]",
                            obj(&[
                                ("type", r#""object""#),
                                (
                                    "properties",
                                    &obj(&[("option", STRING), ("state", INT), ("violated", BOOL)]),
                                ),
                                ("required", &strings(["option", "state", "violated"])),
                            ])
                        ),
                    )]),
                ),
            ],
        ),
        reward: object(
            "tamp.Reward",
            "Reward terms of the last step (unweighted and as -w*t^2), the step reward and the return",
            &[
                ("tick", TICK),
                ("time_s", TIME),
                ("terms", &terms("unweighted terms")),
                ("weighted", &terms("contributions -w * t^2")),
                ("reward", NUM_OR_NULL),
                ("episode_return", NUM_OR_NULL),
            ],
        ),
        option: object(
            "tamp.Option",
            "The running option",
            &[
                ("tick", TICK),
                ("time_s", TIME),
                ("option", r#"{"type":["string","null"]}"#),
                ("option_ticks", INT),
            ],
        ),
        tree: object(
            "tamp.SearchTree",
            "One planning step's search tree (root first) and the chosen path (node ids)",
            &[
                ("step", INT),
                ("time_s", TIME),
                (
                    "nodes",
                    &obj(&[
                        ("type", r#""array""#),
                        (
                            "items",
                            &obj(&[
                                ("type", r#""object""#),
                                (
                                    "properties",
                                    &obj(&[
                                        ("id", INT),
                                        ("parent", r#"{"type":["integer","null"],"minimum":0}"#),
                                        ("option", STRING),
                                        ("visits", INT),
                                        ("value", NUM_OR_NULL),
                                        (
                                            "terminal",
                                            r#"{"type":["string","null"],"description":"collision, violation, goal, ..."}"#,
                                        ),
                                    ]),
                                ),
                                (
                                    "required",
                                    &strings(["id", "parent", "option", "visits", "value", "terminal"]),
                                ),
                            ]),
                        ),
                    ]),
                ),
                (
                    "chosen_path",
                    r#"{"type":"array","items":{"type":"integer","minimum":0}}"#,
                ),
            ],
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_is_a_json_object_schema() {
        let s = all();
        for (name, text) in [
            ("tamp.Layout", &s.layout),
            ("tamp.RunInfo", &s.info),
            ("tamp.EgoState", &s.ego),
            ("tamp.Vehicles", &s.vehicles),
            ("tamp.Predicates", &s.predicates),
            ("tamp.Monitors", &s.monitors),
            ("tamp.Reward", &s.reward),
            ("tamp.Option", &s.option),
            ("tamp.SearchTree", &s.tree),
        ] {
            let v: serde_json::Value = serde_json::from_str(text).expect(name);
            assert_eq!(v["title"], name);
            assert_eq!(v["type"], "object");
            if let Some(props) = v["properties"].as_object() {
                let required: Vec<&str> = v["required"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|r| r.as_str().unwrap())
                    .collect();
                assert_eq!(props.len(), required.len(), "{name}");
                assert!(required.iter().all(|r| props.contains_key(*r)), "{name}");
            }
        }
        let p: serde_json::Value = serde_json::from_str(&s.predicates).unwrap();
        let ego = p["properties"]["ego"]["properties"].as_object().unwrap();
        assert_eq!(ego.len(), Predicate::ALL.len());
        let r: serde_json::Value = serde_json::from_str(&s.reward).unwrap();
        assert_eq!(
            r["properties"]["terms"]["required"].as_array().unwrap().len(),
            REWARD_TERMS.len()
        );
    }
}
