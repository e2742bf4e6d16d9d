//! `KEY=VALUE` overrides of any options struct (CLI `--option`, later job options): KEY is a
//! field path such as `iterations` or `filter.max_cost`, VALUE is parsed as JSON (bare words
//! are taken as strings). Unknown keys are errors that list the available options.

use serde::{Serialize, de::DeserializeOwned};

/// One `KEY=VALUE`: VALUE parsed as JSON, a bare word taken as a string.
pub fn parse(option: &str) -> Result<(String, serde_json::Value), String> {
    let (key, value) = option
        .split_once('=')
        .ok_or_else(|| format!("option {option:?} is not KEY=VALUE"))?;
    let value =
        serde_json::from_str(value).unwrap_or_else(|_| serde_json::Value::String(value.to_owned()));
    Ok((key.to_owned(), value))
}

pub fn apply<T: Serialize + DeserializeOwned>(
    options: &T,
    overrides: &[String],
) -> Result<T, String> {
    let mut doc = serde_json::to_value(options).expect("options serialize");
    for o in overrides {
        let (key, value) = parse(o)?;
        let mut slot = &mut doc;
        for part in key.split('.') {
            slot = slot.get_mut(part).ok_or_else(|| {
                format!(
                    "unknown option {key:?} (options: {})",
                    serde_json::to_string(options).expect("json")
                )
            })?;
        }
        *slot = value;
    }
    serde_json::from_value(doc).map_err(|e| format!("bad option value: {e}"))
}
