//! The dashboard view against stored snapshots (ratatui TestBackend), the too-small message, and
//! the cost of drawing it over a terminal link.

use freshet::backend::FrameStats;
use freshet::dashboard::state::{App, Key, MapMode, Msg};
use freshet::dashboard::view::{draw, ViewOptions};
use freshet::run::mapfile::MapLayers;
use freshet::run::{Event, Frame, RunHeader};
use ratatui::backend::TestBackend;
use ratatui::Terminal;
use std::path::PathBuf;

/// A fixed state: a Gaussian pool on a tilted terrain, fixed figures.
fn fixed_app() -> App {
    let (nx, ny) = (64, 32);
    let mut depth = vec![0.0f32; nx * ny];
    let mut speed = vec![0.0f32; nx * ny];
    let mut terrain = vec![0.0f32; nx * ny];
    for j in 0..ny {
        for i in 0..nx {
            let (x, y) = (i as f32 / nx as f32 - 0.6, j as f32 / ny as f32 - 0.5);
            let d = (1.5 * (-(x * x + y * y) / 0.04).exp() - 0.05).max(0.0);
            depth[j * nx + i] = d;
            speed[j * nx + i] = if d > 0.0 { 2.0 * x.abs() } else { 0.0 };
            terrain[j * nx + i] = 10.0 - 5.0 * x;
        }
    }
    let stats = FrameStats {
        t: 12.5,
        step: 4321,
        dt: 2.5e-3,
        active: 12000,
        airborne: 12,
        emitted: 500,
        removed: 20,
        merged: 0,
        peak_speed: 3.5,
        neighbours_min: 3,
        neighbours_mean: 21.4,
        neighbours_max: 40,
        density_spread: 0.4321,
        rho_ratio_min: 0.05,
        rho_ratio_max: 2.5,
        restraint_mean: 0.125,
        restraint_max: 3.5,
        max_speed: 4.25,
        p99_speed: 3.1,
        volume: 1234.5,
        volume_initial: 1200.0,
        volume_in: 40.0,
        volume_out: 5.5,
        ledger_error: 1.2e-15,
        energy: 9.87e6,
        nan_count: 0,
        cfl: 0.3,
    };
    let mut app = App::new(false);
    app.update(Msg::Run(Event::Started(RunHeader {
        scene: "snapshot".into(),
        backend: "cpu (rayon, 2 threads)".into(),
        dir: PathBuf::from("out/snapshot"),
        end: 50.0,
    })));
    for (k, sps) in [100.0, 250.0, 400.0, 380.0, 420.0].iter().enumerate() {
        let map = MapLayers {
            nx,
            ny,
            t: 12.5,
            step: 4321,
            depth: depth.clone(),
            speed: speed.clone(),
            terrain: terrain.clone(),
        };
        app.update(Msg::Run(Event::Frame(Box::new(Frame {
            stats: stats.clone(),
            steps_per_s: *sps,
            wall_s: k as f64 * 0.5,
            render_fps: Some(2.5),
            map,
        }))));
    }
    app
}

fn render(app: &App, w: u16, h: u16) -> String {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| draw(f, app, &ViewOptions { colour: false }))
        .unwrap();
    let buf = t.backend().buffer().clone();
    let mut s = String::new();
    for y in 0..h {
        for x in 0..w {
            s.push_str(buf[(x, y)].symbol());
        }
        s.push('\n');
    }
    s
}

fn check_snapshot(name: &str, got: &str) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/snapshots")
        .join(name);
    if std::env::var_os("UPDATE_SNAPSHOTS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, got).unwrap();
    }
    let want = std::fs::read_to_string(&path)
        .unwrap_or_else(|_| panic!("{} missing: run with UPDATE_SNAPSHOTS=1", path.display()));
    assert_eq!(
        got, want,
        "{name} differs from the stored snapshot (UPDATE_SNAPSHOTS=1 to accept)"
    );
}

#[test]
fn dashboard_80x24_matches_snapshot() {
    check_snapshot("dashboard_80x24.txt", &render(&fixed_app(), 80, 24));
}

#[test]
fn dashboard_200x60_matches_snapshot() {
    check_snapshot("dashboard_200x60.txt", &render(&fixed_app(), 200, 60));
}

#[test]
fn speed_map_paused_and_help() {
    let mut app = fixed_app();
    app.update(Msg::Key(Key::Char('v')));
    assert_eq!(app.mode(), MapMode::Speed);
    app.update(Msg::Key(Key::Char('p')));
    assert!(
        render(&app, 100, 30).contains("[PAUSING]"),
        "paused only once the solver says so"
    );
    app.solver_idle = true;
    app.update(Msg::Key(Key::Char('?')));
    check_snapshot(
        "dashboard_speed_paused_help_100x30.txt",
        &render(&app, 100, 30),
    );
}

#[test]
fn a_tiny_terminal_says_so() {
    let s = render(&fixed_app(), 20, 6);
    assert!(s.contains("terminal too"), "{s}");
    assert!(s.replace('\n', "").contains("small"), "{s}");
}

#[test]
fn finished_runs_stay_on_screen_marked() {
    let mut app = fixed_app();
    app.update(Msg::Run(Event::Done {
        status: "finished".into(),
        message: None,
        dir: "out/x".into(),
    }));
    let s = render(&app, 80, 24);
    assert!(s.contains("[FINISHED]"), "{s}");
    // q on a finished run quits without asking the run to stop.
    assert_eq!(
        app.update(Msg::Key(Key::Char('q'))),
        freshet::dashboard::state::Action::Quit
    );
    assert!(!app.stopping);
}

/// Bytes a redraw sends over the wire at 200×60 and the CPU time it takes, with the map changing
/// every frame (the worst case). Prints the figures (no timing is asserted: machines are shared)
/// and asserts what keeps a dashboard usable over SSH: a redraw sends only what changed, so a
/// frame with nothing new sends almost nothing and a changing one less than a full screen.
#[test]
fn dashboard_cost_at_200x60() {
    use ratatui::backend::CrosstermBackend;
    use ratatui::layout::Rect;
    use ratatui::{TerminalOptions, Viewport};
    use std::io::Write;
    use std::sync::{Arc, Mutex};
    #[derive(Clone, Default)]
    struct Counter(Arc<Mutex<u64>>);
    impl Write for Counter {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            *self.0.lock().unwrap() += b.len() as u64;
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    for colour in [false, true] {
        let counter = Counter::default();
        let backend = CrosstermBackend::new(counter.clone());
        let mut term = Terminal::with_options(
            backend,
            TerminalOptions {
                viewport: Viewport::Fixed(Rect::new(0, 0, 200, 60)),
            },
        )
        .unwrap();
        let mut app = fixed_app();
        let opts = ViewOptions { colour };
        term.draw(|f| draw(f, &app, &opts)).unwrap();
        let first = *counter.0.lock().unwrap();
        let n = 100;
        let start = std::time::Instant::now();
        for k in 0..n {
            // Move the pool and change the figures, as a live run does.
            if let Some(m) = app.map.as_mut() {
                m.depth.rotate_right(1);
                m.speed.rotate_right(1);
            }
            if let Some(s) = app.stats.as_mut() {
                s.t += 0.1;
                s.step += 40 + k;
            }
            term.draw(|f| draw(f, &app, &opts)).unwrap();
        }
        let per = start.elapsed().as_secs_f64() / n as f64;
        let total = *counter.0.lock().unwrap();
        let bytes = (total - first) as f64 / n as f64;
        term.draw(|f| draw(f, &app, &opts)).unwrap();
        let unchanged = *counter.0.lock().unwrap() - total;
        eprintln!(
            "dashboard 200x60 colour={colour}: first frame {first} B; then {bytes:.0} B and {:.3} ms per redraw → at 10 Hz {:.1} kB/s and {:.2} % of one core",
            per * 1e3,
            bytes * 10.0 / 1e3,
            per * 10.0 * 100.0
        );
        assert!(
            first > 200 * 60 / 2,
            "the first frame draws the screen ({first} B)"
        );
        assert!(
            (unchanged as f64) < 0.01 * first as f64,
            "a redraw with nothing new sent {unchanged} B (a full frame is {first} B)"
        );
        assert!(
            bytes < 0.8 * first as f64,
            "a changing frame sends {bytes:.0} B, nearly a full redraw ({first} B)"
        );
    }
}
