//! The deployment parser on arbitrary text: an error, or a deployment that
//! validates and survives a TOML round trip unchanged.
#![no_main]
use libfuzzer_sys::fuzz_target;
use rollo_runtime::config::Deployment;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(d) = Deployment::parse(text, "fuzz.toml") {
        d.validate().expect("a parsed deployment validates");
        let again = toml::to_string(&d).expect("serialises");
        let back = Deployment::parse(&again, "round trip").expect("reparses");
        assert_eq!(d, back);
    }
});
