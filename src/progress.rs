//! A progress line on stderr for long commands, from a thread of its own so that the work
//! only updates a string: on a terminal it is redrawn in place a few times a second (from the
//! first second on, so quick commands show nothing); elsewhere (a log, a CI job) it is a
//! plain line every few seconds once the command has taken that long. stdout carries only
//! the report either way.

use std::io::{IsTerminal, Write};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Seconds between lines when stderr is not a terminal (also the wait before the first),
/// unless `PATHINT_PROGRESS_SECONDS` says otherwise.
pub const LOG_INTERVAL: f64 = 10.0;

struct Shared {
    text: String,
    done: bool,
}

/// The progress line of one command; dropping it ends the line.
pub struct Progress {
    shared: Arc<(Mutex<Shared>, Condvar)>,
    thread: Option<JoinHandle<()>>,
}

impl Progress {
    /// Starts showing `text` (replaced by [`Progress::set`]); `enabled = false` (`--quiet`)
    /// shows nothing.
    pub fn start(enabled: bool, text: impl Into<String>) -> Self {
        let shared = Arc::new((
            Mutex::new(Shared {
                text: text.into(),
                done: false,
            }),
            Condvar::new(),
        ));
        let thread = enabled.then(|| {
            let shared = Arc::clone(&shared);
            let terminal = std::io::stderr().is_terminal();
            let interval = std::env::var("PATHINT_PROGRESS_SECONDS")
                .ok()
                .and_then(|s| s.parse::<f64>().ok())
                .filter(|s| s.is_finite() && *s > 0.0)
                .unwrap_or(LOG_INTERVAL);
            std::thread::spawn(move || show(&shared, terminal, interval))
        });
        Self { shared, thread }
    }

    /// Replaces the text shown.
    pub fn set(&self, text: impl Into<String>) {
        if self.thread.is_some() {
            self.shared.0.lock().expect("progress lock").text = text.into();
        }
    }
}

impl Drop for Progress {
    fn drop(&mut self) {
        self.shared.0.lock().expect("progress lock").done = true;
        self.shared.1.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn show(shared: &(Mutex<Shared>, Condvar), terminal: bool, interval: f64) {
    let started = Instant::now();
    let (first, every) = if terminal {
        (Duration::from_secs(1), Duration::from_millis(250))
    } else {
        let d = Duration::from_secs_f64(interval);
        (d, d)
    };
    let mut next = started + first;
    let mut drawn = false;
    let mut guard = shared.0.lock().expect("progress lock");
    loop {
        let now = Instant::now();
        if guard.done {
            break;
        }
        if now < next {
            guard = shared.1.wait_timeout(guard, next - now).expect("lock").0;
            continue;
        }
        let line = format!("{} ({:.0} s)", guard.text, started.elapsed().as_secs_f64());
        let mut err = std::io::stderr().lock();
        // Clear to the end of the line: a shorter text leaves no tail of the longer one.
        let _ = if terminal {
            write!(err, "\r{line}\x1b[K")
        } else {
            writeln!(err, "{line}")
        };
        let _ = err.flush();
        drawn = true;
        next = now + every;
    }
    if terminal && drawn {
        let _ = write!(std::io::stderr(), "\r\x1b[K");
    }
}
