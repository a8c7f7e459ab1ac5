//! Running a dependency's code that may panic on bad input: the panic
//! becomes an error carrying its message, and nothing is printed (the
//! default hook would write the panic text and a backtrace to stderr
//! before msk's own located error).

use std::cell::{Cell, RefCell};
use std::sync::Once;

thread_local! {
    /// Set while [`quietly`] runs on this thread.
    static QUIET: Cell<bool> = const { Cell::new(false) };
    /// The message of the panic caught there.
    static MESSAGE: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Installs, once, a hook that stays silent on threads inside [`quietly`]
/// (recording the message) and defers to the previous hook elsewhere, so
/// that panics of msk's own code still report as before.
fn install() {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if QUIET.with(Cell::get) {
                let p = info.payload();
                let text = p
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| p.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "a panic without a message".into());
                MESSAGE.with(|m| *m.borrow_mut() = Some(text));
            } else {
                previous(info);
            }
        }));
    });
}

/// Runs `f`; a panic inside it is returned as `Err(message)`, unprinted.
pub fn quietly<R>(f: impl FnOnce() -> R) -> Result<R, String> {
    install();
    let was = QUIET.with(|q| q.replace(true));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(was));
    r.map_err(|_| {
        MESSAGE
            .with(|m| m.borrow_mut().take())
            .unwrap_or_else(|| "a panic without a message".into())
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_panic_inside_is_an_error_with_its_message() {
        let r: Result<(), String> = super::quietly(|| {
            let v: Vec<u8> = vec![0; 4];
            let n = v.len() + 2;
            let _ = &v[..n];
        });
        let e = r.unwrap_err();
        assert!(e.contains("out of range"), "{e}");
        assert_eq!(super::quietly(|| 7), Ok(7));
    }
}
