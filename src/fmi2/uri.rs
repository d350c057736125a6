//! `fmuResourceLocation` parsing (RES-01).
//!
//! Accepted: `file:///abs/path`, `file:/abs/path`, `file://localhost/abs/path` (scheme and
//! host case-insensitive), with or without trailing slash, `%XX` sequences decoded as raw
//! bytes (the path may then be any byte string the file system accepts, typically UTF-8).
//! Everything else (other schemes, other hosts, relative paths, malformed escapes, an
//! encoded NUL) is rejected with a reason.

use std::ffi::OsString;
use std::os::unix::ffi::OsStringExt;
use std::path::PathBuf;

/// Decodes a `file:` URI into an absolute path. Trailing slashes are removed (except for
/// the root `/`).
pub fn file_uri_to_path(uri: &str) -> Result<PathBuf, String> {
    let rest = strip_prefix_ci(uri, "file:")
        .ok_or_else(|| format!("resource location {uri:?} is not a file: URI"))?;
    let path_part = if let Some(after) = rest.strip_prefix("//") {
        // Authority present: empty or "localhost".
        let (host, path) = match after.find('/') {
            Some(pos) => (
                after.get(..pos).unwrap_or(""),
                after.get(pos..).unwrap_or(""),
            ),
            None => (after, ""),
        };
        if !(host.is_empty() || host.eq_ignore_ascii_case("localhost")) {
            return Err(format!(
                "resource location {uri:?} names the remote host {host:?} (only local files are supported)"
            ));
        }
        if path.is_empty() {
            return Err(format!("resource location {uri:?} has no path"));
        }
        path
    } else if rest.starts_with('/') {
        rest
    } else {
        return Err(format!(
            "resource location {uri:?} is not an absolute file: URI"
        ));
    };
    let mut bytes =
        percent_decode(path_part).map_err(|e| format!("resource location {uri:?}: {e}"))?;
    while bytes.len() > 1 && bytes.last() == Some(&b'/') {
        bytes.pop();
    }
    if bytes.contains(&0) {
        return Err(format!("resource location {uri:?} contains an encoded NUL"));
    }
    Ok(PathBuf::from(OsString::from_vec(bytes)))
}

fn strip_prefix_ci<'a>(s: &'a str, prefix: &str) -> Option<&'a str> {
    let head = s.get(..prefix.len())?;
    if head.eq_ignore_ascii_case(prefix) {
        s.get(prefix.len()..)
    } else {
        None
    }
}

fn hex_val(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

/// Decodes `%XX` escapes into bytes.
pub fn percent_decode(s: &str) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(s.len());
    let mut it = s.bytes();
    while let Some(b) = it.next() {
        if b == b'%' {
            let hi = it.next().and_then(hex_val);
            let lo = it.next().and_then(hex_val);
            match (hi, lo) {
                (Some(h), Some(l)) => out.push(h * 16 + l),
                _ => return Err("malformed percent escape".into()),
            }
        } else {
            out.push(b);
        }
    }
    Ok(out)
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn accepted_forms() {
        for (uri, path) in [
            ("file:///tmp/x/resources", "/tmp/x/resources"),
            ("file:///tmp/x/resources/", "/tmp/x/resources"),
            ("file:/tmp/x/resources", "/tmp/x/resources"),
            ("file:/tmp/x/resources//", "/tmp/x/resources"),
            ("file://localhost/tmp/x", "/tmp/x"),
            ("FILE://LocalHost/tmp/x/", "/tmp/x"),
            ("file:///", "/"),
            ("file:///tmp/a%20b/r%C3%A9s", "/tmp/a b/r\u{e9}s"),
            ("file:///tmp/100%25", "/tmp/100%"),
        ] {
            assert_eq!(file_uri_to_path(uri).unwrap(), Path::new(path), "{uri}");
        }
    }

    #[test]
    fn non_utf8_bytes_are_kept() {
        let p = file_uri_to_path("file:///tmp/%FF").unwrap();
        assert_eq!(p.into_os_string().into_vec(), b"/tmp/\xff".to_vec());
    }

    #[test]
    fn rejected_forms() {
        for uri in [
            "",
            "http://example.com/x",
            "/tmp/x",
            "file:relative/path",
            "file://otherhost/tmp/x",
            "file://localhost",
            "file:///tmp/%zz",
            "file:///tmp/%2",
            "file:///tmp/%00x",
            "fil",
        ] {
            assert!(file_uri_to_path(uri).is_err(), "{uri}");
        }
    }
}
