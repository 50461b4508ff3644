//! A log line per output frame on stdout, for headless runs.

use super::{Output, Sample};
use crate::error::{Error, Result};
use crate::run::log_line;
use std::io::Write;

/// Prints the frames until stdout is closed (`freshet run | head`, a `tee` that died): the run
/// directory is the record, so a closed log stops the log, not a run of many hours.
#[derive(Default)]
pub struct LogLines {
    closed: bool,
}

impl Output for LogLines {
    fn name(&self) -> &'static str {
        "log"
    }

    fn frame(&mut self, at: &Sample) -> Result<()> {
        if let (Some(s), false) = (at.stats, self.closed) {
            self.closed = !say(&log_line(s))?;
        }
        Ok(())
    }
}

/// Writes `line` to stdout. Ok(false) when stdout is closed (a broken pipe); other write
/// errors are errors.
pub fn say(line: &str) -> Result<bool> {
    match writeln!(std::io::stdout().lock(), "{line}") {
        Ok(()) => Ok(true),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(false),
        Err(e) => Err(Error::run(format!("cannot write the log to stdout: {e}"))),
    }
}
