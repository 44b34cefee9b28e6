//! A JSON Schema (schemars' output for the files' own types, their doc comments as the
//! descriptions) as reference rows: one per key, nested objects as dotted paths, array
//! elements as `key[]`.

use serde_json::{Map, Value};

/// One documented key.
pub struct Row {
    /// `a.b`, `a[].c`, `<name>` for a map's keys.
    pub path: String,
    /// The JSON type in words (`integer`, `number or null`, `one of "a", "b"`).
    pub kind: String,
    /// The field's doc comment.
    pub about: String,
}

/// The rows of `schema`'s properties, depth first, keys in alphabetical order (as
/// serde_json's maps keep them).
pub fn rows(schema: &schemars::Schema) -> Vec<Row> {
    let root = schema.as_value();
    let defs = root
        .get("$defs")
        .and_then(Value::as_object)
        .cloned()
        .unwrap_or_default();
    let mut out = Vec::new();
    walk(root, "", &defs, &mut out, 0);
    out
}

/// Follows a `$ref` (and an `anyOf` of one schema and `null`, which is how an `Option` of a
/// type with its own definition reads); whether `null` is allowed.
fn resolve<'a>(s: &'a Value, defs: &'a Map<String, Value>) -> (&'a Value, bool) {
    if let Some(r) = s.get("$ref").and_then(Value::as_str)
        && let Some(d) = r.strip_prefix("#/$defs/").and_then(|n| defs.get(n))
    {
        let (inner, null) = resolve(d, defs);
        return (inner, null);
    }
    if let Some(any) = s.get("anyOf").and_then(Value::as_array) {
        let non_null: Vec<&Value> = any
            .iter()
            .filter(|v| v.get("type").and_then(Value::as_str) != Some("null"))
            .collect();
        if non_null.len() == 1 && non_null.len() < any.len() {
            return (resolve(non_null[0], defs).0, true);
        }
    }
    (s, false)
}

fn types_of(s: &Value) -> Vec<String> {
    match s.get("type") {
        Some(Value::String(t)) => vec![t.clone()],
        Some(Value::Array(ts)) => ts
            .iter()
            .filter_map(|t| t.as_str().map(String::from))
            .collect(),
        _ => Vec::new(),
    }
}

/// The constants of an enum schema with their descriptions.
fn variants(s: &Value) -> Option<Vec<(String, String)>> {
    if let Some(e) = s.get("enum").and_then(Value::as_array) {
        return Some(e.iter().map(|v| (v.to_string(), String::new())).collect());
    }
    let one = s.get("oneOf").and_then(Value::as_array)?;
    one.iter()
        .map(|v| {
            let c = v.get("const").or_else(|| {
                v.get("enum")
                    .and_then(Value::as_array)
                    .filter(|a| a.len() == 1)
                    .map(|a| &a[0])
            })?;
            let about = v.get("description").and_then(Value::as_str).unwrap_or("");
            Some((c.to_string(), about.to_string()))
        })
        .collect()
}

/// The type of `s` in words; `null` appended when allowed.
fn kind(s: &Value, defs: &Map<String, Value>) -> String {
    if s.as_bool() == Some(true) || s.as_object().is_some_and(|o| o.is_empty()) {
        return "any JSON".into();
    }
    let (s, mut null) = resolve(s, defs);
    let mut words = if let Some(vs) = variants(s) {
        let names: Vec<String> = vs.iter().map(|(c, _)| format!("`{c}`")).collect();
        format!("one of {}", names.join(", "))
    } else {
        let mut ts = types_of(s);
        if ts.iter().any(|t| t == "null") {
            null = true;
            ts.retain(|t| t != "null");
        }
        match ts.first().map(String::as_str) {
            Some("array") => {
                let item = s
                    .get("items")
                    .map(|i| kind(i, defs))
                    .or_else(|| {
                        s.get("prefixItems").and_then(Value::as_array).map(|p| {
                            let parts: Vec<String> = p.iter().map(|i| kind(i, defs)).collect();
                            format!("({})", parts.join(", "))
                        })
                    })
                    .unwrap_or_else(|| "any JSON".into());
                match (s.get("minItems"), s.get("maxItems")) {
                    (Some(a), Some(b)) if a == b => format!("array of {a} × {item}"),
                    _ => format!("array of {item}"),
                }
            }
            Some(t) => t.to_string(),
            None => "any JSON".into(),
        }
    };
    if null {
        words.push_str(" or null");
    }
    words
}

fn about(s: &Value, resolved: &Value) -> String {
    let mut text = s
        .get("description")
        .or_else(|| resolved.get("description"))
        .and_then(Value::as_str)
        .unwrap_or("")
        .replace('\n', " ");
    // Rustdoc's intra-doc links (`[`name`]`) read as plain code on the page.
    while let Some(start) = text.find("[`") {
        let Some(len) = text[start..].find("`]") else {
            break;
        };
        let inner = text[start + 1..start + len + 1].to_string();
        text.replace_range(start..start + len + 2, &inner);
    }
    if let Some(vs) = variants(resolved)
        && vs.iter().any(|(_, a)| !a.is_empty())
    {
        let parts: Vec<String> = vs
            .iter()
            .map(|(c, a)| format!("`{c}`: {}", a.trim_end_matches('.')))
            .collect();
        if !text.is_empty() && !text.ends_with('.') {
            text.push('.');
        }
        text = format!("{text} {}.", parts.join("; ")).trim().to_string();
    }
    text
}

fn walk(s: &Value, prefix: &str, defs: &Map<String, Value>, out: &mut Vec<Row>, depth: usize) {
    let (s, _) = resolve(s, defs);
    if depth > 8 {
        return;
    }
    if let Some(props) = s.get("properties").and_then(Value::as_object) {
        for (key, p) in props {
            let path = format!("{prefix}{key}");
            push(p, path, defs, out, depth);
        }
    }
    if let Some(extra) = s.get("additionalProperties").filter(|v| v.is_object()) {
        push(extra, format!("{prefix}<key>"), defs, out, depth);
    }
}

fn push(p: &Value, path: String, defs: &Map<String, Value>, out: &mut Vec<Row>, depth: usize) {
    let (inner, _) = resolve(p, defs);
    out.push(Row {
        path: path.clone(),
        kind: kind(p, defs),
        about: about(p, inner),
    });
    if inner.get("properties").is_some() || inner.get("additionalProperties").is_some() {
        walk(inner, &format!("{path}."), defs, out, depth + 1);
    } else if let Some(items) = inner.get("items") {
        let (item, _) = resolve(items, defs);
        if item.get("properties").is_some() {
            walk(item, &format!("{path}[]."), defs, out, depth + 1);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A nested type with an optional field, an enum and an array of objects: the rows
    /// name each key with its type and doc comment.
    #[test]
    fn rows_of_a_nested_type() {
        #[derive(schemars::JsonSchema)]
        #[allow(dead_code)]
        struct Inner {
            /// A count.
            n: u32,
        }
        #[derive(schemars::JsonSchema)]
        #[allow(dead_code)]
        enum Mode {
            /// First.
            A,
            /// Second.
            B,
        }
        #[derive(schemars::JsonSchema)]
        #[allow(dead_code)]
        struct Outer {
            /// Maybe a number.
            x: Option<f64>,
            /// The mode.
            mode: Mode,
            /// Inner ones.
            items: Vec<Inner>,
            /// A pair.
            pair: [f32; 2],
        }
        let rows = rows(&schemars::schema_for!(Outer));
        let got: Vec<(String, String, String)> = rows
            .into_iter()
            .map(|r| (r.path, r.kind, r.about))
            .collect();
        let want = [
            ("items", "array of object", "Inner ones."),
            ("items[].n", "integer", "A count."),
            (
                "mode",
                "one of `\"A\"`, `\"B\"`",
                "The mode. `\"A\"`: First; `\"B\"`: Second.",
            ),
            ("pair", "array of 2 × number", "A pair."),
            ("x", "number or null", "Maybe a number."),
        ];
        let want: Vec<(String, String, String)> = want
            .iter()
            .map(|(a, b, c)| (a.to_string(), b.to_string(), c.to_string()))
            .collect();
        assert_eq!(got, want);
    }
}
