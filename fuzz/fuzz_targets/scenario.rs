//! Scenario overrides (`--param key=value`, one per line) on arbitrary
//! text: an error naming the key, or a scenario that builds.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rollo_model::simulation::Scenario;
use rollo_runtime::scenario::ScenarioConfig;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let pairs: Vec<String> = text.lines().take(8).map(str::to_string).collect();
    let base = ScenarioConfig::from_scenario(&Scenario::paper_trajectory());
    if let Ok(cfg) = base.with_overrides(None, &pairs) {
        let _ = cfg.build("fuzz");
    }
});
