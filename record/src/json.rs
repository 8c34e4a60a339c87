//! A minimal JSON writer for the messages written every tick.
//!
//! `serde_json` with derived `Serialize` spent most of a recorded tick escaping the same field
//! names again and again. The per-tick messages are written here instead, as constant text
//! (field names, escaped once) with the values between. Numbers and strings are formatted
//! exactly as `serde_json` formats them (the same float formatter; non-finite floats are `null`),
//! and unit tests check every message against its `serde` definition.

use serde_json::ser::{CompactFormatter, Formatter};

/// Appends constant JSON text.
#[inline]
pub fn raw(out: &mut Vec<u8>, text: &str) {
    out.extend_from_slice(text.as_bytes());
}

/// Appends an `f32` as `serde_json` writes it (shortest round-trip form; `null` if not finite).
#[inline]
pub fn f32(out: &mut Vec<u8>, v: f32) {
    if v.is_finite() {
        let _ = CompactFormatter.write_f32(out, v);
    } else {
        out.extend_from_slice(b"null");
    }
}

/// Appends an unsigned integer.
#[inline]
pub fn uint(out: &mut Vec<u8>, v: u64) {
    let _ = CompactFormatter.write_u64(out, v);
}

#[inline]
pub fn boolean(out: &mut Vec<u8>, v: bool) {
    out.extend_from_slice(if v { b"true" } else { b"false" });
}

/// Appends a JSON string (quoted, escaped as `serde_json` escapes it).
#[inline]
pub fn string(out: &mut Vec<u8>, s: &str) {
    if s.bytes().any(|b| b == b'"' || b == b'\\' || b < 0x20) {
        let _ = serde_json::to_writer(&mut *out, s);
    } else {
        out.push(b'"');
        out.extend_from_slice(s.as_bytes());
        out.push(b'"');
    }
}

/// `"name":` (escaped), the text before a field's value.
pub fn key(name: &str) -> String {
    let mut out = Vec::with_capacity(name.len() + 3);
    string(&mut out, name);
    out.push(b':');
    String::from_utf8(out).expect("JSON text is UTF-8")
}

/// The length of `text` without the whitespace between JSON tokens (see `minify`).
pub const fn minified_len(text: &[u8]) -> usize {
    let (mut i, mut n, mut in_string, mut escaped) = (0, 0, false, false);
    while i < text.len() {
        let b = text[i];
        if in_string {
            n += 1;
            if escaped {
                escaped = false;
            } else if b == b'\\' {
                escaped = true;
            } else if b == b'"' {
                in_string = false;
            }
        } else if !matches!(b, b' ' | b'\n' | b'\r' | b'\t') {
            n += 1;
            in_string = b == b'"';
        }
        i += 1;
    }
    n
}

/// `text` (a JSON document) without the whitespace between its tokens: the same document,
/// computed at compile time. `N` must be `minified_len(text)`.
pub const fn minify<const N: usize>(text: &[u8]) -> [u8; N] {
    let mut out = [0u8; N];
    let (mut i, mut n, mut in_string, mut escaped) = (0, 0, false, false);
    while i < text.len() {
        let b = text[i];
        let keep = in_string || !matches!(b, b' ' | b'\n' | b'\r' | b'\t');
        if in_string {
            if escaped {
                escaped = false;
            } else if b == b'\\' {
                escaped = true;
            } else if b == b'"' {
                in_string = false;
            }
        } else if keep {
            in_string = b == b'"';
        }
        if keep {
            out[n] = b;
            n += 1;
        }
        i += 1;
    }
    assert!(n == N, "N must be minified_len(text)");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_formatted_as_serde_json_formats_them() {
        for v in [
            0.0f32,
            -0.0,
            1.0,
            0.1,
            17.199268,
            -2.0,
            1e-7,
            3.4e38,
            f32::NAN,
            f32::INFINITY,
        ] {
            let mut out = Vec::new();
            f32(&mut out, v);
            assert_eq!(out, serde_json::to_vec(&v).unwrap(), "{v}");
        }
        for s in ["", "world", "G (a -> b)", "quote \" and \\ and \n tab\t", "ünï"] {
            let mut out = Vec::new();
            string(&mut out, s);
            assert_eq!(out, serde_json::to_vec(s).unwrap(), "{s}");
        }
        let mut out = Vec::new();
        uint(&mut out, u64::MAX);
        assert_eq!(out, u64::MAX.to_string().as_bytes());
        assert_eq!(key("a\"b"), "\"a\\\"b\":");
    }

    #[test]
    fn minify_keeps_the_document() {
        const TEXT: &str = "{ \"a b\" : [1, 2,\n\t3], \"s\": \"x \\\" y\\\\\", \"t\" : true }";
        const N: usize = minified_len(TEXT.as_bytes());
        const MIN: [u8; N] = minify(TEXT.as_bytes());
        assert_eq!(
            std::str::from_utf8(&MIN).unwrap(),
            "{\"a b\":[1,2,3],\"s\":\"x \\\" y\\\\\",\"t\":true}"
        );
        let a: serde_json::Value = serde_json::from_slice(&MIN).unwrap();
        let b: serde_json::Value = serde_json::from_str(TEXT).unwrap();
        assert_eq!(a, b);
    }
}
