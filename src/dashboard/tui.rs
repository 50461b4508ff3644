//! The terminal side: raw mode and the alternate screen (restored on every exit path, panics
//! included, by ratatui's init/restore and its panic hook), key events, and redraws at most ten
//! times a second whatever the step rate. The solver never waits for the screen: it sends
//! frames over a channel and reads its [`Control`] flags.

use super::state::{Action, App, Key, Msg};
use super::view::{draw, ViewOptions};
use crate::error::{Error, Result};
use crate::run::{Control, Event};
use ratatui::crossterm::event::{self, Event as TermEvent, KeyCode, KeyEventKind, KeyModifiers};
use std::sync::mpsc::{Receiver, TryRecvError};
use std::time::{Duration, Instant};

/// Redraw period: at most 10 Hz.
pub const REDRAW: Duration = Duration::from_millis(100);

/// Colour unless NO_COLOR is set or the terminal is dumb.
pub fn colour_supported() -> bool {
    std::env::var_os("NO_COLOR").is_none()
        && std::env::var("TERM").map(|t| t != "dumb").unwrap_or(false)
}

/// Runs the dashboard until the user quits. With a `control` (a live run), q stops the run and
/// the dashboard waits for it to write its outputs; a finished run stays on screen until q.
pub fn dashboard(rx: Receiver<Event>, control: Option<&Control>) -> Result<()> {
    let mut terminal =
        ratatui::try_init().map_err(|e| Error::run(format!("cannot set up the terminal: {e}")))?;
    let res = event_loop(&mut terminal, rx, control);
    ratatui::restore();
    res
}

fn event_loop(
    terminal: &mut ratatui::DefaultTerminal,
    rx: Receiver<Event>,
    control: Option<&Control>,
) -> Result<()> {
    let mut app = App::new(control.is_none());
    let opts = ViewOptions {
        colour: colour_supported(),
    };
    let mut dirty = true;
    let mut last_draw = Instant::now() - REDRAW;
    let mut quitting = false;
    let io = |e: std::io::Error| Error::run(format!("terminal: {e}"));
    loop {
        loop {
            match rx.try_recv() {
                Ok(ev) => {
                    app.update(Msg::Run(ev));
                    dirty = true;
                }
                Err(TryRecvError::Disconnected) => {
                    // The solver ended without saying so (it panicked): show it, do not wait.
                    if app.finished.is_none() {
                        app.finished = Some((
                            "failed".into(),
                            Some("the solver thread ended without a result".into()),
                        ));
                        dirty = true;
                    }
                    break;
                }
                Err(TryRecvError::Empty) => break,
            }
        }
        // A signal (SIGINT, SIGTERM) stops the run like q does.
        if let Some(c) = control {
            let idle = c.idle();
            if idle != app.solver_idle {
                app.solver_idle = idle;
                dirty = true;
            }
            if c.stopping() && !quitting {
                quitting = true;
                app.stopping = true;
                dirty = true;
            }
        }
        if quitting && (app.finished.is_some() || control.is_none()) {
            return Ok(());
        }
        if dirty && last_draw.elapsed() >= REDRAW {
            terminal.draw(|f| draw(f, &app, &opts)).map_err(io)?;
            last_draw = Instant::now();
            dirty = false;
        }
        let wait = if dirty {
            REDRAW.saturating_sub(last_draw.elapsed())
        } else {
            REDRAW
        };
        if event::poll(wait.max(Duration::from_millis(5))).map_err(io)? {
            match event::read().map_err(io)? {
                TermEvent::Key(k) if k.kind != KeyEventKind::Release => {
                    let key = match k.code {
                        KeyCode::Char('c') if k.modifiers.contains(KeyModifiers::CONTROL) => {
                            Key::CtrlC
                        }
                        KeyCode::Char(c) => Key::Char(c),
                        KeyCode::Esc => Key::Esc,
                        _ => continue,
                    };
                    match app.update(Msg::Key(key)) {
                        Action::Quit => {
                            quitting = true;
                            if let Some(c) = control {
                                c.stop();
                            }
                        }
                        Action::TogglePause => {
                            if let Some(c) = control {
                                c.toggle_pause();
                            }
                        }
                        Action::None => {}
                    }
                    dirty = true;
                }
                TermEvent::Resize(..) => dirty = true,
                _ => {}
            }
        }
    }
}
