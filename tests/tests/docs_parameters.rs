//! `docs/simulation.md`'s table of terrain and reference kinds is the
//! types' own: every kind the table lists exists, every kind that exists is
//! listed, and each row names exactly the fields its kind takes. The
//! fields are read from the types through serde (the error a table with an
//! unknown field gets names the expected ones), not from a second list.

use rollo_model::control::{AngularVelocityReference, TrajectoryReference};
use rollo_model::terrain::AnalyticTerrain;
use serde::de::DeserializeOwned;

const DOC: &str = include_str!("../../docs/simulation.md");

/// The backticked words of `text`, in order.
fn ticked(text: &str) -> Vec<String> {
    text.split('`')
        .skip(1)
        .step_by(2)
        .map(str::to_string)
        .collect()
}

/// The names a serde error on `toml` (a table) for `T` says it expected.
fn expected<T: DeserializeOwned + std::fmt::Debug>(toml_text: &str) -> Vec<String> {
    let e = toml::from_str::<T>(toml_text).expect_err(toml_text);
    let msg = e.message().to_string();
    let after = msg
        .split_once("expected")
        .unwrap_or_else(|| panic!("{toml_text}: {msg}"))
        .1;
    let mut names = ticked(after);
    names.sort();
    names
}

/// The kinds of `T` and, for each, its fields (sorted).
fn kinds_of<T: DeserializeOwned + std::fmt::Debug>() -> Vec<(String, Vec<String>)> {
    expected::<T>("kind = \"zz-no-such-kind\"")
        .into_iter()
        .map(|k| {
            let fields = match toml::from_str::<T>(&format!("kind = \"{k}\"\nzz_no_such_field = 1"))
            {
                // A kind without fields takes an unknown one silently.
                Ok(_) => Vec::new(),
                Err(_) => expected::<T>(&format!("kind = \"{k}\"\nzz_no_such_field = 1")),
            };
            (k, fields)
        })
        .collect()
}

/// The table's rows for `key` (the first column's text contains it): kind,
/// backticked fields, whole row.
fn rows(key: &str) -> Vec<(String, Vec<String>, String)> {
    let table = DOC
        .split("### Terrains and references by kind")
        .nth(1)
        .expect("docs/simulation.md has the kinds table");
    table
        .lines()
        .skip_while(|l| !l.starts_with('|'))
        .take_while(|l| l.starts_with('|'))
        .skip(2)
        .filter_map(|l| {
            let cols: Vec<&str> = l.split('|').map(str::trim).collect();
            (cols[1].contains(key)).then(|| {
                let kind = ticked(cols[2]).remove(0);
                let mut fields = ticked(cols[3]);
                fields.sort();
                (kind, fields, l.to_string())
            })
        })
        .collect()
}

fn check<T: DeserializeOwned + std::fmt::Debug>(key: &str) {
    let doc = rows(key);
    let types = kinds_of::<T>();
    let mut doc_kinds: Vec<&String> = doc.iter().map(|r| &r.0).collect();
    let mut type_kinds: Vec<&String> = types.iter().map(|t| &t.0).collect();
    doc_kinds.sort();
    type_kinds.sort();
    assert_eq!(
        doc_kinds, type_kinds,
        "{key}: the kinds documented and the kinds there are"
    );
    for (kind, fields) in &types {
        let row = doc.iter().find(|r| &r.0 == kind).unwrap();
        assert_eq!(
            &row.1, fields,
            "{key} `{kind}`: the fields documented and taken"
        );
    }
}

#[test]
fn terrain_kinds_and_fields_are_the_documented_ones() {
    check::<AnalyticTerrain>("`terrain`");
    // A bump's fields are written out (not ticked) in the row's text.
    let bump =
        expected::<AnalyticTerrain>("kind = \"gaussian-bumps\"\nbumps = [{zz_no_such_field = 1}]");
    let row = &rows("`terrain`")
        .into_iter()
        .find(|r| r.0 == "gaussian-bumps")
        .unwrap()
        .2;
    for f in bump {
        assert!(row.contains(&f), "a bump's field `{f}` is not in {row}");
    }
}

#[test]
fn reference_kinds_and_fields_are_the_documented_ones() {
    check::<TrajectoryReference>("(trajectory law)");
    check::<AngularVelocityReference>("(angular-velocity law)");
}
