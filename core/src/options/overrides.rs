//! `KEY=VALUE` overrides of any options struct (CLI `--option`, job options): KEY is a field
//! path such as `iterations` or `filter.max_cost`, VALUE is JSON (a bare word is a string).
//! Unknown keys and values of the wrong type are errors that name the key.

use serde::{Serialize, de::DeserializeOwned};
use serde_json::Value;

use super::OptionError;

/// One `KEY=VALUE`: VALUE parsed as JSON, a bare word taken as a string.
pub fn parse(option: &str) -> Result<(String, Value), OptionError> {
    let (key, value) = option.split_once('=').ok_or_else(|| {
        OptionError::new(option, "expected KEY=VALUE (e.g. --option iterations=6)")
    })?;
    if key.is_empty() {
        return Err(OptionError::new(option, "the KEY of KEY=VALUE is empty"));
    }
    let value = serde_json::from_str(value).unwrap_or_else(|_| Value::String(value.to_owned()));
    Ok((key.to_owned(), value))
}

/// Parses every `KEY=VALUE`.
pub fn parse_all(options: &[String]) -> Result<Vec<(String, Value)>, OptionError> {
    options.iter().map(|o| parse(o)).collect()
}

/// Every dotted key of `doc` that holds a value (not an object), sorted.
pub fn keys(doc: &Value) -> Vec<String> {
    fn walk(prefix: &str, v: &Value, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                for (k, v) in m {
                    let key = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&key, v, out);
                }
            }
            _ => out.push(prefix.to_owned()),
        }
    }
    let mut out = Vec::new();
    walk("", doc, &mut out);
    out.sort();
    out
}

/// `options` with each `(key, value)` of `pairs` applied in order. An unknown key, or a value
/// the field cannot hold, is an error naming that key.
pub fn apply<T: Serialize + DeserializeOwned>(
    options: &T,
    pairs: &[(String, Value)],
) -> Result<T, OptionError> {
    let mut doc = serde_json::to_value(options).expect("options serialize");
    for (key, value) in pairs {
        let mut slot = &mut doc;
        for part in key.split('.') {
            let next = match slot {
                // An object holds fields; a leaf (number, string, …) has no sub-keys.
                Value::Object(m) => m.get_mut(part),
                _ => None,
            };
            slot = match next {
                Some(s) => s,
                None => {
                    let known = keys(&serde_json::to_value(options).expect("options serialize"));
                    return Err(OptionError::new(
                        key,
                        format!("unknown option (the options are: {})", known.join(", ")),
                    ));
                }
            };
        }
        if slot.is_object() {
            return Err(OptionError::new(
                key,
                "is a group of options: set one of its fields (e.g. KEY.FIELD=VALUE)",
            ));
        }
        *slot = value.clone();
        // Checked per key, so a bad value is blamed on the key that brought it.
        if let Err(e) = serde_json::from_value::<T>(doc.clone()) {
            return Err(OptionError::new(key, format!("bad value {value}: {e}")));
        }
    }
    Ok(serde_json::from_value(doc).expect("checked after each override"))
}

/// [`apply`] for `KEY=VALUE` strings.
pub fn apply_strings<T: Serialize + DeserializeOwned>(
    options: &T,
    overrides: &[String],
) -> Result<T, OptionError> {
    apply(options, &parse_all(overrides)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Serialize, Deserialize, PartialEq)]
    struct Inner {
        b: f32,
    }
    #[derive(Debug, Serialize, Deserialize, PartialEq)]
    struct Outer {
        a: u32,
        name: String,
        inner: Inner,
    }

    fn outer() -> Outer {
        Outer {
            a: 1,
            name: "x".into(),
            inner: Inner { b: 0.5 },
        }
    }

    #[test]
    fn overrides_name_the_key_they_fail_on() {
        let o = apply_strings(
            &outer(),
            &["a=3".into(), "inner.b=2".into(), "name=y z".into()],
        )
        .unwrap();
        assert_eq!((o.a, o.inner.b, o.name.as_str()), (3, 2.0, "y z"));
        for (bad, key, says) in [
            ("nope=1", "nope", "unknown option"),
            ("inner.c=1", "inner.c", "the options are: a, inner.b, name"),
            ("a.b=1", "a.b", "unknown option"),
            ("a=-5", "a", "bad value -5"),
            ("a=1e12", "a", "bad value"),
            ("a=ten", "a", "bad value \"ten\""),
            ("inner=1", "inner", "group of options"),
            ("a", "a", "KEY=VALUE"),
            ("=1", "=1", "empty"),
        ] {
            let e = apply_strings(&outer(), &[bad.into()]).unwrap_err();
            assert_eq!(e.key, key, "{bad}: {e}");
            assert!(e.to_string().contains(says), "{bad}: {e}");
        }
    }
}
