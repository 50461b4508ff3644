//! The live dashboard (ratatui, the Elm pattern): [`state`] holds the model and its `update`,
//! [`view`] draws it, [`map`] is the ASCII depth-map widget, [`tui`] owns the terminal and the
//! event loop, [`watch`] follows a run directory written by another process.

pub mod map;
pub mod state;
pub mod tui;
pub mod view;
pub mod watch;
