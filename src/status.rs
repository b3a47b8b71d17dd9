//! What the program is doing right now, for a person watching a terminal: the stage that
//! runs and the model call in flight. The library says it ([`say`]); the command line shows
//! it in a spinner when stderr is a terminal ([`watch`]); with nobody watching it costs a lock.

use std::sync::Mutex;

type Hook = Box<dyn Fn(&str) + Send + Sync>;

static HOOK: Mutex<Option<Hook>> = Mutex::new(None);

/// Tells the watcher, if any, what runs now.
pub fn say(what: &str) {
    if let Some(h) = HOOK.lock().unwrap_or_else(|e| e.into_inner()).as_ref() {
        h(what);
    }
}

/// Shows every [`say`] through `hook` until the returned guard is dropped.
pub fn watch(hook: impl Fn(&str) + Send + Sync + 'static) -> Watching {
    *HOOK.lock().unwrap_or_else(|e| e.into_inner()) = Some(Box::new(hook));
    Watching(())
}

/// Stops the watching on drop.
pub struct Watching(());

impl Drop for Watching {
    fn drop(&mut self) {
        HOOK.lock().unwrap_or_else(|e| e.into_inner()).take();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn a_watcher_sees_what_is_said_while_it_watches() {
        let seen = Arc::new(Mutex::new(Vec::new()));
        let s = seen.clone();
        let guard = watch(move |w| s.lock().unwrap().push(w.to_owned()));
        say("detect");
        drop(guard);
        say("after");
        assert_eq!(*seen.lock().unwrap(), ["detect"]);
    }
}
