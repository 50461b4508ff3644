//! The two kinds of failure a user can see, and the exit codes they map to (docs/architecture.md §2):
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

/// 1-based line and column (in characters, as an editor counts them) of a byte offset in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut offset = offset.min(text.len());
    while !text.is_char_boundary(offset) {
        offset -= 1;
    }
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |p| p + 1);
    (line, before[line_start..].chars().count() + 1)
}

/// `file:line:col: message`, then the offending line with a caret under the column (drawn by
/// annotate-snippets, which counts columns in characters, so text such as "ü" before the
/// error does not shift it).
pub fn located(file: &str, text: &str, offset: usize, msg: &str) -> String {
    use annotate_snippets::{AnnotationKind, Group, Level, Renderer, Snippet};
    let (line, col) = line_col(text, offset);
    let mut at = offset.min(text.len());
    while !text.is_char_boundary(at) {
        at -= 1;
    }
    let end = text[at..].chars().next().map_or(at, |c| at + c.len_utf8());
    // Point at one character; at a line's end, at the end itself.
    let span = if end > at && &text[at..end] != "\n" {
        at..end
    } else {
        at..at
    };
    let report = [Group::with_level(Level::ERROR).element(
        Snippet::source(text)
            .path(file)
            .annotation(AnnotationKind::Primary.span(span)),
    )];
    let snippet = Renderer::plain().render(&report);
    format!("{file}:{line}:{col}: {msg}\n{snippet}")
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

    #[test]
    fn columns_count_characters_and_the_caret_follows() {
        // "ü" is two bytes but one character: the `x` is column 16 (byte 17).
        let t = "a = 1 # Zürich x\n";
        let off = t.find('x').unwrap();
        assert_eq!(line_col(t, off), (1, 16));
        let m = located("s.toml", t, off, "bad");
        assert!(m.starts_with("s.toml:1:16: bad"), "{m}");
        let lines: Vec<&str> = m.lines().collect();
        let src = lines.iter().find(|l| l.contains("Zürich")).unwrap();
        let caret = lines.iter().find(|l| l.trim_end().ends_with('^')).unwrap();
        // The caret sits under the `x`, counted in characters.
        let x_col = src.chars().position(|c| c == 'x').unwrap();
        let caret_col = caret.chars().position(|c| c == '^').unwrap();
        assert_eq!(x_col, caret_col, "\n{m}");
    }
}
