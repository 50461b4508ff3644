//! The dashboard's model and its update function.

use crate::backend::FrameStats;
use crate::run::mapfile::MapLayers;
use crate::run::Event;
use std::collections::VecDeque;
use std::path::PathBuf;

/// Which field the map shows; `v` cycles.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MapMode {
    Depth,
    Speed,
    Terrain,
}

impl MapMode {
    pub fn next(self) -> MapMode {
        match self {
            MapMode::Depth => MapMode::Speed,
            MapMode::Speed => MapMode::Terrain,
            MapMode::Terrain => MapMode::Depth,
        }
    }
    pub fn label(self) -> &'static str {
        match self {
            MapMode::Depth => "depth (m)",
            MapMode::Speed => "speed (m/s)",
            MapMode::Terrain => "terrain (m)",
        }
    }
}

/// What a key asks of the owner of the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    None,
    /// Stop the run cleanly (q), or leave the dashboard if the run is over.
    Quit,
    TogglePause,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Key {
    Char(char),
    Esc,
    CtrlC,
}

#[derive(Debug, Clone)]
pub enum Msg {
    Run(Event),
    Key(Key),
}

#[derive(Debug, Clone, Default)]
pub struct App {
    pub scene: String,
    pub backend: String,
    pub dir: PathBuf,
    pub end: f64,
    /// `watch`ing a run started elsewhere (keys cannot pause or stop it).
    pub watching: bool,
    pub stats: Option<FrameStats>,
    pub steps_per_s: f64,
    /// Output frames per wall second.
    pub frames_per_s: f64,
    /// Rendered frames per wall second, when the run renders.
    pub render_fps: Option<f64>,
    /// Steps/s at the latest frames, for the sparkline.
    pub history: VecDeque<u64>,
    pub map: Option<MapLayers>,
    pub mode: Option<MapMode>,
    pub paused: bool,
    /// The solver has acknowledged the pause (it steps no more until resumed).
    pub solver_idle: bool,
    pub help: bool,
    pub stopping: bool,
    /// Set when the run is over: (status, message).
    pub finished: Option<(String, Option<String>)>,
    last_wall: Option<f64>,
}

pub const HISTORY: usize = 120;

impl App {
    pub fn new(watching: bool) -> App {
        App {
            watching,
            mode: Some(MapMode::Depth),
            ..Default::default()
        }
    }

    pub fn mode(&self) -> MapMode {
        self.mode.unwrap_or(MapMode::Depth)
    }

    pub fn update(&mut self, msg: Msg) -> Action {
        match msg {
            Msg::Run(Event::Started(h)) => {
                self.scene = h.scene;
                self.backend = h.backend;
                self.dir = h.dir;
                self.end = h.end;
            }
            Msg::Run(Event::Frame(f)) => {
                if let Some(w) = self.last_wall {
                    if f.wall_s > w {
                        self.frames_per_s = 1.0 / (f.wall_s - w);
                    }
                }
                self.last_wall = Some(f.wall_s);
                self.steps_per_s = f.steps_per_s;
                self.render_fps = f.render_fps;
                self.history
                    .push_back(f.steps_per_s.max(0.0).round() as u64);
                while self.history.len() > HISTORY {
                    self.history.pop_front();
                }
                self.stats = Some(f.stats);
                if f.map.nx > 0 {
                    self.map = Some(f.map);
                }
            }
            Msg::Run(Event::Done {
                status,
                message,
                dir,
            }) => {
                self.dir = dir;
                self.finished = Some((status, message));
                self.paused = false;
                self.stopping = false;
            }
            Msg::Key(k) => return self.key(k),
        }
        Action::None
    }

    fn key(&mut self, k: Key) -> Action {
        match k {
            Key::Char('q') | Key::Esc | Key::CtrlC => {
                if self.finished.is_none() && !self.watching {
                    self.stopping = true;
                }
                Action::Quit
            }
            Key::Char('p') if self.finished.is_none() && !self.watching => {
                self.paused = !self.paused;
                Action::TogglePause
            }
            Key::Char('v') => {
                self.mode = Some(self.mode().next());
                Action::None
            }
            Key::Char('?') | Key::Char('h') => {
                self.help = !self.help;
                Action::None
            }
            _ => Action::None,
        }
    }
}
