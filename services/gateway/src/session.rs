//! The Zenoh session and what the gateway declares on it: the router, the
//! credentials (owner-only in the run folder), the schemas and the
//! description of its key space.

use std::path::Path;

use anyhow::{Context, Result, anyhow};
use rollo_interfaces::schema::{Message, idl};
use rollo_interfaces::{
    ControlReference, Diagnostics, PathCommand, PositionFix, RotorCommand, StateEstimate,
    TerrainAnswer, TerrainQuery, TrueState, topics,
};
use rollo_relay::{KeySpace, SessionSettings, encoding};
use rollo_runtime::config::GatewayConfig;
use zenoh::Wait;

/// The Zenoh session of `g`: a router on the listen endpoints (other
/// computers connect to it as clients or peers), connected where told,
/// multicast scouting as told (off by default), user/password
/// authentication when a credentials file is given (checked here first, so
/// that a bad file is named with its line).
pub fn open_session(g: &GatewayConfig, run_dir: &Path) -> Result<zenoh::Session> {
    let dictionary = match &g.credentials_file {
        Some(f) => {
            let text = std::fs::read_to_string(f).with_context(|| {
                format!("key `gateway.credentials_file`: reading {}", f.display())
            })?;
            let users = rollo_relay::parse_credentials(&text, &f.display().to_string())?;
            // Zenoh's own reader takes bare `user:password` lines only: it
            // gets the parsed list, owner-only, in the run folder.
            let clean = run_dir.join("gateway-credentials");
            let body: String = users.iter().map(|(u, p)| format!("{u}:{p}\n")).collect();
            write_private(&clean, body.as_bytes())?;
            Some(clean.display().to_string())
        }
        None => None,
    };
    let settings = SessionSettings {
        mode: "router".into(),
        listen: g.listen.clone(),
        connect: g.connect.clone(),
        multicast_scouting: g.multicast_scouting,
        user: g.user.clone().zip(g.password.clone()),
        dictionary_file: dictionary,
    };
    let json = rollo_relay::zenoh_config(&settings);
    let config = zenoh::Config::from_json5(&json)
        .map_err(|e| anyhow!("the gateway's Zenoh configuration: {e}"))?;
    zenoh::open(config).wait().map_err(|e| {
        anyhow!(
            "opening the Zenoh session (listen {:?}, connect {:?}): {e}",
            g.listen,
            g.connect
        )
    })
}

/// Writes `bytes` to `path`, readable by its owner only.
pub(crate) fn write_private(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    use std::os::unix::fs::OpenOptionsExt;
    let _ = std::fs::remove_file(path);
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
        .with_context(|| format!("writing {}", path.display()))?;
    f.write_all(bytes)
        .with_context(|| format!("writing {}", path.display()))
}

/// The types the gateway answers schemas for: (type name, IDL).
pub(crate) fn schemas() -> Vec<(&'static str, String)> {
    fn s<T: Message>() -> (&'static str, String) {
        (T::TYPE_NAME, idl::<T>())
    }
    vec![
        s::<StateEstimate>(),
        s::<ControlReference>(),
        s::<RotorCommand>(),
        s::<Diagnostics>(),
        s::<TrueState>(),
        s::<PositionFix>(),
        s::<TerrainAnswer>(),
        s::<TerrainQuery>(),
        s::<PathCommand>(),
    ]
}

/// The type name carried on an inbound topic.
pub(crate) fn inbound_type(topic: &str) -> &'static str {
    match topic {
        t if t == topics::POSITION => PositionFix::TYPE_NAME,
        t if t == topics::PATH_COMMAND => PathCommand::TYPE_NAME,
        _ => "rollo.MapFile.v1",
    }
}

/// The relay's description, answered at `rollo/{robot}/@topics`.
pub fn description(g: &GatewayConfig, keys: &KeySpace, out_types: &[(&str, &str)]) -> String {
    let out: Vec<_> = out_types
        .iter()
        .map(|(topic, ty)| {
            serde_json::json!({"topic": topic, "key": keys.topic(topic), "type": ty,
                "encoding": encoding(ty), "schema_key": keys.schema(ty), "rate_hz": g.out_rate_hz})
        })
        .collect();
    let inbound: Vec<_> = g
        .inbound
        .iter()
        .map(|topic| {
            let ty = inbound_type(topic);
            serde_json::json!({"topic": topic, "key": keys.inbound(topic), "type": ty,
                "schema_key": keys.schema(ty)})
        })
        .collect();
    serde_json::json!({
        "robot": g.robot,
        "out": out,
        "in": inbound,
        "terrain": g.terrain_queryable.then(|| serde_json::json!({
            "key": keys.terrain(),
            "query_type": TerrainQuery::TYPE_NAME,
            "answer_type": TerrainAnswer::TYPE_NAME,
        })),
    })
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rollo_interfaces::{PathCommand, StateEstimate};

    #[test]
    fn the_description_names_every_relayed_key_and_its_type() {
        let g = GatewayConfig::default();
        let k = KeySpace::new(&g.robot);
        let d: serde_json::Value = serde_json::from_str(&description(
            &g,
            &k,
            &[("state/estimate", StateEstimate::TYPE_NAME)],
        ))
        .unwrap();
        assert_eq!(d["out"][0]["key"], "rollo/rollo/state/estimate");
        assert_eq!(
            d["out"][0]["schema_key"],
            "rollo/rollo/@schema/rollo.StateEstimate.v2"
        );
        assert_eq!(d["in"][1]["key"], "rollo/rollo/in/control/path");
        assert_eq!(d["terrain"]["key"], "rollo/rollo/terrain/jet");
        assert!(
            schemas()
                .iter()
                .any(|(t, idl)| *t == PathCommand::TYPE_NAME && idl.contains("start_time_s"))
        );
    }
}
