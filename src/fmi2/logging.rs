//! Log categories, their enablement (LOG-02/03) and message formatting (LOG-05/06).
//!
//! The logger callback is called only from inside an API call, on the calling thread, with
//! no lock held (LOG-08), with the instance's own name and componentEnvironment (LOG-07),
//! a category from `<LogCategories>` (LOG-01), and a fully formatted message in which `%`
//! and `#` are doubled (LOG-05), valid UTF-8, without trailing newline, at most
//! [`MAX_MESSAGE_BYTES`] bytes (LOG-06).

use super::types::{fmi2CallbackLogger, fmi2ComponentEnvironment, Status};
use std::ffi::{CStr, CString};

/// Largest message passed to the logger, in bytes, excluding the terminating NUL.
pub const MAX_MESSAGE_BYTES: usize = 1000;

/// The log categories declared in `<LogCategories>` (MD-07), in declaration order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Category {
    Events,
    StatusWarning,
    StatusDiscard,
    StatusError,
    StatusFatal,
    All,
    FmiCalls,
}

impl Category {
    pub const ALL: [Category; 7] = [
        Category::Events,
        Category::StatusWarning,
        Category::StatusDiscard,
        Category::StatusError,
        Category::StatusFatal,
        Category::All,
        Category::FmiCalls,
    ];

    pub const fn name(self) -> &'static str {
        match self {
            Category::Events => "logEvents",
            Category::StatusWarning => "logStatusWarning",
            Category::StatusDiscard => "logStatusDiscard",
            Category::StatusError => "logStatusError",
            Category::StatusFatal => "logStatusFatal",
            Category::All => "logAll",
            Category::FmiCalls => "logFmiCalls",
        }
    }

    pub const fn c_name(self) -> &'static CStr {
        match self {
            Category::Events => c"logEvents",
            Category::StatusWarning => c"logStatusWarning",
            Category::StatusDiscard => c"logStatusDiscard",
            Category::StatusError => c"logStatusError",
            Category::StatusFatal => c"logStatusFatal",
            Category::All => c"logAll",
            Category::FmiCalls => c"logFmiCalls",
        }
    }

    pub fn from_name(s: &str) -> Option<Category> {
        Category::ALL.iter().copied().find(|c| c.name() == s)
    }

    /// The `logStatus*` category matching a non-OK status (LOG-04); OK maps to logEvents.
    pub const fn for_status(s: Status) -> Category {
        match s {
            Status::Ok | Status::Pending => Category::Events,
            Status::Warning => Category::StatusWarning,
            Status::Discard => Category::StatusDiscard,
            Status::Error => Category::StatusError,
            Status::Fatal => Category::StatusFatal,
        }
    }

    const fn bit(self) -> u8 {
        1 << (self as u8)
    }
}

/// Which categories are enabled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LogConfig {
    bits: u8,
}

impl LogConfig {
    /// LOG-02: warning/error/fatal always on; events, discard and FMI calls with `loggingOn`.
    pub fn new(logging_on: bool) -> Self {
        let mut c = LogConfig { bits: 0 };
        c.set(Category::StatusWarning, true);
        c.set(Category::StatusError, true);
        c.set(Category::StatusFatal, true);
        if logging_on {
            c.set(Category::Events, true);
            c.set(Category::StatusDiscard, true);
            c.set(Category::FmiCalls, true);
            c.set(Category::All, true);
        }
        c
    }

    pub fn is_enabled(&self, c: Category) -> bool {
        self.bits & c.bit() != 0
    }

    pub fn set(&mut self, c: Category, on: bool) {
        if c == Category::All {
            self.set_all(on);
        } else if on {
            self.bits |= c.bit();
        } else {
            self.bits &= !c.bit();
        }
        // logAll reads as enabled exactly when every other category is.
        let others = Category::ALL
            .iter()
            .filter(|c| **c != Category::All)
            .fold(0u8, |m, c| m | c.bit());
        if (self.bits & others) == others {
            self.bits |= Category::All.bit();
        } else {
            self.bits &= !Category::All.bit();
        }
    }

    pub fn set_all(&mut self, on: bool) {
        self.bits = if on {
            Category::ALL.iter().fold(0u8, |m, c| m | c.bit())
        } else {
            0
        };
    }
}

/// Formats a message for the logger: prefix `"<function>: "`, `%` and `#` doubled, NUL and
/// line breaks replaced by spaces, no trailing whitespace, truncated (with `...`) so that
/// the result has at most [`MAX_MESSAGE_BYTES`] bytes.
pub fn format_message(prefix: &str, msg: &str) -> CString {
    let mut out = String::with_capacity((prefix.len() + msg.len() + 2).min(MAX_MESSAGE_BYTES));
    let text = if prefix.is_empty() {
        msg.trim_end().to_owned()
    } else {
        format!("{prefix}: {}", msg.trim_end())
    };
    const ELLIPSIS: &str = "...";
    let mut truncated = false;
    for ch in text.chars() {
        let piece: (char, Option<char>) = match ch {
            '%' => ('%', Some('%')),
            '#' => ('#', Some('#')),
            '\0' | '\n' | '\r' => (' ', None),
            c => (c, None),
        };
        let need = piece.0.len_utf8() + piece.1.map_or(0, char::len_utf8);
        if out.len() + need > MAX_MESSAGE_BYTES - ELLIPSIS.len() {
            truncated = true;
            break;
        }
        out.push(piece.0);
        if let Some(c) = piece.1 {
            out.push(c);
        }
    }
    if truncated {
        out.push_str(ELLIPSIS);
    }
    let trimmed_len = out.trim_end().len();
    out.truncate(trimmed_len);
    // No NUL can remain (replaced above); fall back to an empty message regardless.
    CString::new(out).unwrap_or_default()
}

/// The host's logger as copied at instantiation.
#[derive(Clone)]
pub struct Logger {
    pub callback: Option<fmi2CallbackLogger>,
    pub env: fmi2ComponentEnvironment,
    pub instance_name: CString,
}

impl Logger {
    /// Calls the host's logger if it exists and `cat` is enabled.
    pub fn emit(&self, cfg: &LogConfig, status: Status, cat: Category, prefix: &str, msg: &str) {
        if !cfg.is_enabled(cat) {
            return;
        }
        if let Some(cb) = self.callback {
            let text = format_message(prefix, msg);
            // SAFETY: the host provided this logger for this instance; all string arguments
            // are NUL-terminated and live for the duration of the call; no variadic
            // arguments are passed and every '%' in the text is escaped.
            unsafe {
                cb(
                    self.env,
                    self.instance_name.as_ptr(),
                    status,
                    cat.c_name().as_ptr(),
                    text.as_ptr(),
                );
            }
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::indexing_slicing)]
mod tests {
    use super::*;
    use crate::fmi2::codegen::LOG_CATEGORIES;

    #[test]
    fn categories_match_model_description() {
        let names: Vec<&str> = Category::ALL.iter().map(|c| c.name()).collect();
        let md: Vec<&str> = LOG_CATEGORIES.iter().map(|(n, _)| *n).collect();
        assert_eq!(names, md);
        for c in Category::ALL {
            assert_eq!(c.c_name().to_str().unwrap(), c.name());
            assert_eq!(Category::from_name(c.name()), Some(c));
        }
        assert_eq!(Category::from_name("nope"), None);
    }

    #[test]
    fn default_enablement_log02() {
        let off = LogConfig::new(false);
        for c in [
            Category::StatusWarning,
            Category::StatusError,
            Category::StatusFatal,
        ] {
            assert!(off.is_enabled(c));
        }
        for c in [
            Category::Events,
            Category::StatusDiscard,
            Category::FmiCalls,
        ] {
            assert!(!off.is_enabled(c));
        }
        let on = LogConfig::new(true);
        for c in Category::ALL {
            assert!(on.is_enabled(c));
        }
        let mut x = LogConfig::new(true);
        x.set_all(false);
        for c in Category::ALL {
            assert!(!x.is_enabled(c));
        }
        x.set(Category::All, true);
        assert!(x.is_enabled(Category::FmiCalls));
        x.set(Category::FmiCalls, false);
        assert!(!x.is_enabled(Category::All));
        assert!(x.is_enabled(Category::Events));
    }

    #[test]
    fn escaping_and_limits() {
        let m = format_message("fmi2SetReal", "100% of #1 %s%n\n");
        assert_eq!(m.to_str().unwrap(), "fmi2SetReal: 100%% of ##1 %%s%%n");
        let m = format_message("", "a\0b\r\nc\n");
        assert_eq!(m.to_str().unwrap(), "a b  c");
        let long = "x%".repeat(2000);
        let m = format_message("f", &long);
        let s = m.to_str().unwrap();
        assert!(s.len() <= MAX_MESSAGE_BYTES, "{}", s.len());
        assert!(s.ends_with("..."));
        // Never a lone '%' from splitting a pair.
        let body = s.trim_end_matches("...");
        assert_eq!(body.matches('%').count() % 2, 0);
        // Multi-byte characters are never split.
        let m = format_message("f", &"\u{e9}".repeat(2000));
        assert!(m.to_str().is_ok());
        assert!(m.as_bytes().len() <= MAX_MESSAGE_BYTES);
    }
}
