//! The rules of the service, with no HTTP and no SQL: roles, satellites and stations as they
//! are accepted, a pass's on-board clock offset and TLE age, run states and the comparison of
//! two runs, uplink limits, the gate a run must pass and the uplink state machine, and the gain
//! design shared by the API and the CLI.
pub mod alarms;
pub mod calibrations;
pub mod clock;
pub mod error;
pub mod gains;
pub mod roles;
pub mod runs;
pub mod satellites;
pub mod stations;
pub mod uplinks;
pub mod users;

use crate::radio::Callsign;
pub use error::{from_json, RuleError, RuleKind, RuleResult};

/// An optional callsign field, validated and normalised (`rs13s-1` → `RS13S-1`); 422 naming
/// the field otherwise.
pub fn callsign_field(call: Option<String>) -> RuleResult<Option<String>> {
    call.map(|c| {
        Callsign::parse(&c)
            .map(|c| c.to_string())
            .map_err(|e| RuleError::invalid(e).field("callsign"))
    })
    .transpose()
}

/// JSON Merge Patch (RFC 7396): members of `patch` replace those of `target`, `null` removes
/// one, objects merge recursively, anything else replaces the whole.
pub fn merge_patch(target: &mut serde_json::Value, patch: &serde_json::Value) {
    use serde_json::Value;
    let Value::Object(members) = patch else {
        *target = patch.clone();
        return;
    };
    if !target.is_object() {
        *target = Value::Object(Default::default());
    }
    let object = target.as_object_mut().expect("made an object above");
    for (key, value) in members {
        if value.is_null() {
            object.remove(key);
        } else {
            merge_patch(object.entry(key.clone()).or_insert(Value::Null), value);
        }
    }
}

/// `current` with a merge patch applied, read back as `T` (so that every rule of `T`'s
/// deserialisation holds, unknown fields included): 422 naming the field that does not fit.
pub fn patched<T: serde::Serialize + serde::de::DeserializeOwned>(
    current: &T,
    patch: &serde_json::Value,
) -> RuleResult<T> {
    if !patch.is_object() {
        return Err(RuleError::invalid("a patch is a JSON object (RFC 7396)"));
    }
    let mut value = serde_json::to_value(current).map_err(RuleError::corrupt)?;
    merge_patch(&mut value, patch);
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        RuleError::invalid(format!("`{path}`: {}", e.into_inner())).field(path)
    })
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    /// The examples of RFC 7396, appendix A.
    #[test]
    fn merge_patch_follows_rfc_7396() {
        for (target, patch, result) in [
            (json!({"a": "b"}), json!({"a": "c"}), json!({"a": "c"})),
            (
                json!({"a": "b"}),
                json!({"b": "c"}),
                json!({"a": "b", "b": "c"}),
            ),
            (json!({"a": "b"}), json!({"a": null}), json!({})),
            (
                json!({"a": "b", "b": "c"}),
                json!({"a": null}),
                json!({"b": "c"}),
            ),
            (json!({"a": ["b"]}), json!({"a": "c"}), json!({"a": "c"})),
            (json!({"a": "c"}), json!({"a": ["b"]}), json!({"a": ["b"]})),
            (
                json!({"a": {"b": "c"}}),
                json!({"a": {"b": "d", "c": null}}),
                json!({"a": {"b": "d"}}),
            ),
            (
                json!({"a": [{"b": "c"}]}),
                json!({"a": [1]}),
                json!({"a": [1]}),
            ),
            (json!(["a", "b"]), json!(["c", "d"]), json!(["c", "d"])),
            (json!({"a": "b"}), json!(["c"]), json!(["c"])),
            (json!({"a": "foo"}), json!(null), json!(null)),
            (json!({"a": "foo"}), json!("bar"), json!("bar")),
            (
                json!({"e": null}),
                json!({"a": 1}),
                json!({"e": null, "a": 1}),
            ),
            (
                json!([1, 2]),
                json!({"a": "b", "c": null}),
                json!({"a": "b"}),
            ),
            (
                json!({}),
                json!({"a": {"bb": {"ccc": null}}}),
                json!({"a": {"bb": {}}}),
            ),
        ] {
            let mut t = target.clone();
            super::merge_patch(&mut t, &patch);
            assert_eq!(t, result, "{target} + {patch}");
        }
    }
}
