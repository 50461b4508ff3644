//! A log line per output frame on stdout, for headless runs.

use super::{Output, Sample};
use crate::error::Result;
use crate::run::log_line;

pub struct LogLines;

impl Output for LogLines {
    fn name(&self) -> &'static str {
        "log"
    }

    fn frame(&mut self, at: &Sample) -> Result<()> {
        if let Some(s) = at.stats {
            println!("{}", log_line(s));
        }
        Ok(())
    }
}
