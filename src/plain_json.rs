//! JSON decoding errors in the words of the documents people write, not of the Rust types that
//! read them: serde says "invalid type: integer `1`, expected struct PostedState with 4 elements
//! at line 1 column 56"; a client should read "the number 1, expected an object (or an array of 4
//! values) (line 1, column 56)". Used by the API and the file readers alike.

/// Why a document could not be decoded.
#[derive(Debug)]
pub struct Failure {
    /// The failing field's path (`.` for the document itself).
    pub field: String,
    pub error: serde_json::Error,
    /// The document is JSON, of another shape than the one expected.
    pub shape: bool,
}

impl Failure {
    /// The error in plain words, without its position.
    pub fn words(&self) -> String {
        let text = self.error.to_string();
        // serde_json appends " at line L column C".
        let bare = text.rsplit_once(" at line ").map_or(text.as_str(), |(head, _)| head);
        sentence(bare, self.shape)
    }

    /// The error in plain words, with its position.
    pub fn describe(&self) -> String {
        match self.error.line() {
            0 => self.words(),
            line => format!("{} (line {line}, column {})", self.words(), self.error.column()),
        }
    }
}

/// Decodes `bytes` as `T`, telling why not in a [`Failure`].
pub fn decode<'a, T: serde::Deserialize<'a>>(bytes: &'a [u8]) -> Result<T, Failure> {
    let fail = |field: String, error: serde_json::Error| {
        // serde_json calls an array with too many elements a syntax error; it is JSON of another
        // shape, like one with too few.
        let shape = error.classify() == serde_json::error::Category::Data
            || serde_json::from_slice::<serde::de::IgnoredAny>(bytes).is_ok();
        Failure { field, error, shape }
    };
    let mut de = serde_json::Deserializer::from_slice(bytes);
    let value = serde_path_to_error::deserialize(&mut de).map_err(|e| fail(e.path().to_string(), e.into_inner()))?;
    de.end().map_err(|e| fail(".".into(), e))?;
    Ok(value)
}

/// A deserializer's message (serde's wording, as query strings and paths give it) in plain words.
pub fn rephrase(message: &str) -> String {
    sentence(message, true)
}

fn sentence(bare: &str, shape: bool) -> String {
    let quoted = |s: &str| s.replace('`', "\"");
    if let Some(rest) = bare.strip_prefix("invalid type: ") {
        let (got, expected) = rest.split_once(", expected ").unwrap_or((rest, "another type"));
        return format!("{}, expected {}", found(got), wanted(expected));
    }
    if let Some(rest) = bare.strip_prefix("invalid length ") {
        let (n, expected) = rest.split_once(", expected ").unwrap_or((rest, "another length"));
        let plural = if n == "1" { "" } else { "s" };
        return format!("{n} element{plural}, expected {}", wanted(expected));
    }
    if let Some(rest) = bare.strip_prefix("invalid value: ") {
        let (got, expected) = rest.split_once(", expected ").unwrap_or((rest, "another value"));
        return format!("{} is out of range, expected {}", found(got), wanted(expected));
    }
    if let Some(rest) = bare.strip_prefix("unknown field ") {
        let (field, allowed) = rest.split_once(", expected ").unwrap_or((rest, ""));
        let allowed = allowed.trim_start_matches("one of ");
        return match allowed {
            "" | "there are no fields" => format!("unknown field {}", quoted(field)),
            _ => format!("unknown field {}; the fields here are {}", quoted(field), quoted(allowed)),
        };
    }
    if let Some(rest) = bare.strip_prefix("unknown variant ") {
        let (value, allowed) = rest.split_once(", expected ").unwrap_or((rest, ""));
        return format!("unknown value {}; allowed: {}", quoted(value), quoted(allowed.trim_start_matches("one of ")));
    }
    if let Some(field) = bare.strip_prefix("missing field ") {
        return format!("the field {} is required", quoted(field));
    }
    if let Some(field) = bare.strip_prefix("duplicate field ") {
        return format!("the field {} appears twice", quoted(field));
    }
    // A fixed-length array given more elements ends early in serde_json's eyes.
    if bare == "trailing characters" && shape {
        return "too many elements".into();
    }
    bare.to_string()
}

/// What was found, as serde's `Unexpected` prints it.
fn found(got: &str) -> String {
    let value = |prefix: &str| got.strip_prefix(prefix).map(|v| v.trim_matches('`').to_string());
    if let Some(v) = value("integer ").or_else(|| value("floating point ")) {
        return format!("the number {v}");
    }
    if let Some(v) = value("boolean ") {
        return format!("the value {v}");
    }
    match got {
        "sequence" => "an array".into(),
        "map" => "an object".into(),
        "unit value" => "null".into(),
        _ => got.to_string(),
    }
}

/// What was expected, as the Rust type's `expecting` (or its name) says it.
pub fn wanted(expected: &str) -> String {
    let words = match expected {
        "usize" | "u64" | "u32" | "u16" | "u8" => "a whole number, not negative",
        "isize" | "i64" | "i32" | "i16" | "i8" => "a whole number",
        "f64" | "f32" => "a number",
        "a sequence" => "an array",
        "a map" => "an object",
        "a boolean" => "true or false",
        _ => "",
    };
    if !words.is_empty() {
        return words.into();
    }
    if let Some(rest) = expected.strip_prefix("struct ") {
        // `struct Name with N elements`: a struct read from an array of its fields.
        return match rest.split_once(" with ") {
            Some((_, n)) => format!("an object (or an array of {} values)", n.trim_end_matches(" elements")),
            None => "an object".into(),
        };
    }
    if let Some(n) = expected.strip_prefix("an array of length ") {
        return format!("an array of {n} elements");
    }
    if expected.starts_with("enum ") {
        return "one of the documented values".into();
    }
    expected.replace('`', "\"")
}

#[cfg(test)]
mod tests {
    use super::decode;
    use serde::Deserialize;

    #[allow(dead_code)]
    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct State {
        x: f64,
        y: f64,
    }

    #[allow(dead_code)]
    #[derive(Debug, Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Doc {
        states: Vec<State>,
        ego: Option<usize>,
        size: Option<[f64; 2]>,
        kind: Option<Kind>,
    }

    #[derive(Debug, Deserialize)]
    #[serde(rename_all = "lowercase")]
    enum Kind {
        Soft,
        Hard,
    }

    fn err(text: &str) -> String {
        decode::<Doc>(text.as_bytes()).unwrap_err().describe()
    }

    #[test]
    fn names_json_not_rust() {
        let cases = [
            (r#"{"states":"x"}"#, r#"string "x", expected an array (line 1, column 13)"#),
            (r#"{"states":[[1]]}"#, "1 element, expected an object (or an array of 2 values) (line 1, column 14)"),
            (r#"{"states":[1]}"#, "the number 1, expected an object (line 1, column 12)"),
            (
                r#"{"states":[],"ego":-1}"#,
                "the number -1 is out of range, expected a whole number, not negative (line 1, column 21)",
            ),
            (r#"{"states":[],"ego":1.5}"#, "the number 1.5, expected a whole number, not negative (line 1, column 22)"),
            (r#"{"states":[],"size":[1]}"#, "1 element, expected an array of 2 elements (line 1, column 23)"),
            (r#"{"states":[],"size":[1,2,3]}"#, "too many elements (line 1, column 26)"),
            (
                r#"{"states":[],"more":1}"#,
                r#"unknown field "more"; the fields here are "states", "ego", "size", "kind" (line 1, column 19)"#,
            ),
            (r#"{"states":[],"kind":"x"}"#, r#"unknown value "x"; allowed: "soft" or "hard" (line 1, column 23)"#),
            (r#"{"states":[{"x":1}]}"#, r#"the field "y" is required (line 1, column 18)"#),
            (r#"{"states":[],"states":[]}"#, r#"the field "states" appears twice (line 1, column 21)"#),
        ];
        for (text, words) in cases {
            let got = err(text);
            assert_eq!(got, words, "{text}");
            for internal in ["struct", "usize", "sequence", "`"] {
                assert!(!got.contains(internal), "{text}: {got}");
            }
        }
    }
}
