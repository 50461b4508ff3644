//! The two kinds of failure a user can see, and the exit codes they map to (DESIGN §2):
//! bad input (scene, DEM, flags) exits 2; a run that fails (instability, I/O) exits 1.

use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The user's input is wrong. The message says what and where.
    #[error("{0}")]
    BadInput(String),
    /// The run could not complete. The message says why; outputs so far are kept.
    #[error("{0}")]
    RunFailed(String),
}

impl Error {
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::BadInput(_) => 2,
            Error::RunFailed(_) => 1,
        }
    }

    pub fn bad(msg: impl Into<String>) -> Self {
        Error::BadInput(msg.into())
    }

    pub fn run(msg: impl Into<String>) -> Self {
        Error::RunFailed(msg.into())
    }

    /// The same kind of error with `note` on a line of its own after the message.
    pub fn with_context(self, note: &str) -> Self {
        match self {
            Error::BadInput(m) => Error::BadInput(format!("{m}\n{note}")),
            Error::RunFailed(m) => Error::RunFailed(format!("{m}\n{note}")),
        }
    }

    /// An I/O failure while reading an input the user named.
    pub fn input_io(path: &Path, e: std::io::Error) -> Self {
        Error::BadInput(format!("{}: cannot read: {e}", path.display()))
    }

    /// An I/O failure while writing outputs.
    pub fn output_io(path: &Path, e: std::io::Error) -> Self {
        Error::RunFailed(format!("{}: cannot write: {e}", path.display()))
    }
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

/// 1-based line and column of a byte offset in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(offset, |p| offset - p - 1) + 1;
    (line, col)
}

/// `file:line:col: message`, followed by the offending line and a caret under the column.
pub fn located(file: &str, text: &str, offset: usize, msg: &str) -> String {
    let (line, col) = line_col(text, offset);
    let src = text.lines().nth(line - 1).unwrap_or("");
    format!(
        "{file}:{line}:{col}: {msg}\n  | {src}\n  | {caret:>width$}",
        caret = "^",
        width = col
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_is_one_based() {
        let t = "a = 1\nbb = 2\n";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 6), (2, 1));
        assert_eq!(line_col(t, 11), (2, 6));
    }
}
