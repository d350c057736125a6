//! Panic containment for the exported functions (ABI-03, ABI-06).
//!
//! [`contain`] runs a closure under `catch_unwind` and returns the panic message, with its
//! source location, as an `Err`. A panic hook is installed once (on first use); it chains to
//! the previous hook for every panic that does not happen inside [`contain`], and for those
//! that do, it only records message and location instead of printing to the host's stderr
//! (the FMU reports through the logger instead).
//!
//! Nothing of this is on the heap: the hook is a function item and the previous hook (std's
//! default in a cdylib, whose std no other code shares) a zero-sized box, so a host that
//! `dlclose`s the library orphans no allocation (valgrind, tests_py/test_load_unload.py).

use std::any::Any;
use std::cell::{Cell, RefCell};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::{Once, OnceLock};

thread_local! {
    static DEPTH: Cell<u32> = const { Cell::new(0) };
    static LAST: RefCell<Option<String>> = const { RefCell::new(None) };
}

static HOOK: Once = Once::new();

// `PanicHookInfo`, the type's name since Rust 1.81, is newer than the crate's rust-version.
#[allow(deprecated)]
type PanicHook = dyn Fn(&std::panic::PanicInfo<'_>) + Sync + Send + 'static;

/// The hook that was installed before ours; ours chains to it.
static PREVIOUS: OnceLock<Box<PanicHook>> = OnceLock::new();

fn payload_text(p: &(dyn Any + Send)) -> String {
    if let Some(s) = p.downcast_ref::<&str>() {
        (*s).to_owned()
    } else if let Some(s) = p.downcast_ref::<String>() {
        s.clone()
    } else {
        "non-string panic payload".to_owned()
    }
}

fn install_hook() {
    HOOK.call_once(|| {
        let _ = PREVIOUS.set(std::panic::take_hook());
        std::panic::set_hook(Box::new(hook));
    });
}

#[allow(deprecated)] // see PanicHook
fn hook(info: &std::panic::PanicInfo<'_>) {
    if DEPTH.with(Cell::get) > 0 {
        let msg = payload_text(info.payload());
        let text = match info.location() {
            Some(l) => format!("{msg} (at {}:{}:{})", l.file(), l.line(), l.column()),
            None => msg,
        };
        LAST.with(|s| *s.borrow_mut() = Some(text));
    } else if let Some(previous) = PREVIOUS.get() {
        previous(info);
    }
}

/// Runs `f`, converting a panic into `Err(message with location)`.
pub fn contain<R>(f: impl FnOnce() -> R) -> Result<R, String> {
    install_hook();
    DEPTH.with(|d| d.set(d.get().saturating_add(1)));
    let r = catch_unwind(AssertUnwindSafe(f));
    DEPTH.with(|d| d.set(d.get().saturating_sub(1)));
    r.map_err(|payload| {
        LAST.with(|s| s.borrow_mut().take())
            .unwrap_or_else(|| payload_text(&*payload))
    })
}

#[cfg(test)]
#[allow(clippy::panic, clippy::unwrap_used)]
mod tests {
    use super::contain;

    #[test]
    fn panics_become_messages_with_location() {
        assert_eq!(contain(|| 5), Ok(5));
        let e = contain(|| -> i32 { panic!("boom {}", 7) }).unwrap_err();
        assert!(e.starts_with("boom 7 (at "), "{e}");
        assert!(e.contains("panic_guard.rs"), "{e}");
        // Nested use and recovery.
        let outer = contain(|| contain(|| panic!("inner")).unwrap_err());
        assert!(outer.unwrap().starts_with("inner"));
    }
}
