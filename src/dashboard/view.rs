//! Draws the [`App`]: a header, the figures on the left, the map on the right, keys at the foot.

use super::map::{range, MapWidget, RAMP};
use super::state::App;
use ratatui::layout::{Alignment, Constraint, Direction, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::text::{Line, Span};
use ratatui::widgets::{Block, Borders, Clear, Paragraph, Sparkline, Wrap};
use ratatui::Frame;

/// The smallest terminal the layout fits.
pub const MIN_WIDTH: u16 = 60;
pub const MIN_HEIGHT: u16 = 18;

pub struct ViewOptions {
    pub colour: bool,
}

/// Four significant figures, in at most 9 characters.
fn g(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 {
        "0".into()
    } else if (0.01..1e4).contains(&a) {
        let d = 3usize.saturating_sub(a.log10().floor().max(0.0) as usize);
        format!("{v:.d$}")
    } else {
        format!("{v:.2e}")
    }
}

fn si(v: f64) -> String {
    let a = v.abs();
    if a >= 1e9 {
        format!("{:.2}G", v / 1e9)
    } else if a >= 1e6 {
        format!("{:.2}M", v / 1e6)
    } else if a >= 1e4 {
        format!("{:.1}k", v / 1e3)
    } else {
        format!("{v:.0}")
    }
}

pub fn draw(f: &mut Frame, app: &App, opts: &ViewOptions) {
    let area = f.area();
    if area.width < MIN_WIDTH || area.height < MIN_HEIGHT {
        let msg = format!(
            "terminal too small: {}×{}, freshet needs {MIN_WIDTH}×{MIN_HEIGHT} (q quits)",
            area.width, area.height
        );
        f.render_widget(Paragraph::new(msg).wrap(Wrap { trim: true }), area);
        return;
    }
    let rows = Layout::default()
        .direction(Direction::Vertical)
        .constraints([
            Constraint::Length(4),
            Constraint::Min(10),
            Constraint::Length(1),
        ])
        .split(area);
    header(f, app, rows[0]);
    let side = (area.width / 3).clamp(34, 46);
    let cols = Layout::default()
        .direction(Direction::Horizontal)
        .constraints([Constraint::Length(side), Constraint::Min(20)])
        .split(rows[1]);
    figures(f, app, cols[0]);
    map(f, app, cols[1], opts);
    let keys = if app.watching {
        " q quit · v map · ? help  (watching)"
    } else {
        " q quit · p pause · v map · ? help"
    };
    f.render_widget(
        Paragraph::new(keys).style(Style::default().add_modifier(Modifier::DIM)),
        rows[2],
    );
    if app.help {
        help(f, area);
    }
}

fn header(f: &mut Frame, app: &App, area: Rect) {
    let s = app.stats.clone().unwrap_or_default();
    let state = match (&app.finished, app.stopping, app.paused) {
        (Some((st, _)), _, _) => st.to_uppercase(),
        (None, true, _) => "STOPPING".into(),
        (None, false, true) if app.solver_idle || app.watching => "PAUSED".into(),
        (None, false, true) => "PAUSING".into(),
        _ if app.scene.is_empty() => "STARTING".into(),
        _ if app.watching => "WATCHING".into(),
        _ => "RUNNING".into(),
    };
    let title = Line::from(vec![
        Span::styled(" freshet ", Style::default().add_modifier(Modifier::BOLD)),
        Span::raw(format!("· {} · {} ", app.scene, app.backend)),
        Span::styled(
            format!("[{state}]"),
            Style::default().add_modifier(Modifier::BOLD),
        ),
    ]);
    let progress = if app.end > 0.0 {
        100.0 * s.t / app.end
    } else {
        0.0
    };
    let mut lines = vec![
        Line::from(format!(
            "t {:.3} / {} s ({progress:.0} %)  step {}  dt {:.2e} s  CFL {:.2}",
            s.t, app.end, s.step, s.dt, s.cfl
        )),
        Line::from(format!(
            "particles {}  airborne {}  emitted {}  removed {}{}",
            s.active,
            s.airborne,
            s.emitted,
            s.removed,
            if s.merged > 0 {
                format!("  merged {}", s.merged)
            } else {
                String::new()
            }
        )),
    ];
    if let Some((_, Some(m))) = &app.finished {
        lines = vec![Line::from(Span::styled(
            m.lines().next().unwrap_or("").to_string(),
            Style::default().fg(Color::Red),
        ))];
    }
    f.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(title)),
        area,
    );
}

fn figures(f: &mut Frame, app: &App, area: Rect) {
    let s = app.stats.clone().unwrap_or_default();
    let parts = Layout::default()
        .direction(Direction::Vertical)
        .constraints([Constraint::Length(4), Constraint::Min(8)])
        .split(area);
    let data: Vec<u64> = app.history.iter().copied().collect();
    let spark = Sparkline::default()
        .block(Block::default().borders(Borders::ALL).title(format!(
            " {} steps/s · {:.1} frames/s ",
            si(app.steps_per_s),
            app.frames_per_s
        )))
        .data(&data);
    f.render_widget(spark, parts[0]);
    let row = |k: &str, v: String| {
        Line::from(vec![
            Span::styled(
                format!("{k:<12}"),
                Style::default().add_modifier(Modifier::DIM),
            ),
            Span::raw(v),
        ])
    };
    let mut lines = vec![
        row(
            "neighbours",
            format!(
                "{} / {:.1} / {}",
                s.neighbours_min, s.neighbours_mean, s.neighbours_max
            ),
        ),
        row("density", format!("spread {:.4}", s.density_spread)),
        row(
            "  ρ/ρ0",
            format!("{} … {}", g(s.rho_ratio_min), g(s.rho_ratio_max)),
        ),
        row(
            "restraint",
            format!("{} / {} m/s²", g(s.restraint_mean), g(s.restraint_max)),
        ),
        row(
            "speed",
            format!("max {} p99 {} m/s", g(s.max_speed), g(s.p99_speed)),
        ),
        row("volume", format!("{} m³", g(s.volume))),
        row(
            "  in / out",
            format!("{} / {} m³", g(s.volume_in), g(s.volume_out)),
        ),
        row("  ledger", format!("{:.1e}", s.ledger_error)),
        row("energy", format!("{} J", g(s.energy))),
        row("NaN", format!("{}", s.nan_count)),
    ];
    if let Some(r) = app.render_fps {
        lines.push(row("render", format!("{r:.2} frames/s")));
    }
    f.render_widget(
        Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" figures ")),
        parts[1],
    );
}

fn map(f: &mut Frame, app: &App, area: Rect, opts: &ViewOptions) {
    let mode = app.mode();
    let Some(m) = &app.map else {
        f.render_widget(
            Paragraph::new("waiting for the first frame…")
                .block(Block::default().borders(Borders::ALL).title(" map ")),
            area,
        );
        return;
    };
    let (lo, hi) = range(m, mode);
    let legend = format!(
        " '{}'={lo:.3}  '{}'={hi:.3} ",
        RAMP[1] as char,
        RAMP[RAMP.len() - 1] as char
    );
    let block = Block::default()
        .borders(Borders::ALL)
        .title(format!(" {} [v] ", mode.label()))
        .title_bottom(Line::from(legend).alignment(Alignment::Right));
    let inner = block.inner(area);
    f.render_widget(block, area);
    f.render_widget(
        MapWidget {
            map: m,
            mode,
            colour: opts.colour,
        },
        inner,
    );
}

fn help(f: &mut Frame, area: Rect) {
    let w = 56.min(area.width);
    let h = 11.min(area.height);
    let r = Rect {
        x: area.x + (area.width - w) / 2,
        y: area.y + (area.height - h) / 2,
        width: w,
        height: h,
    };
    let text = vec![
        Line::from("q   stop the run cleanly (outputs + checkpoint), then quit"),
        Line::from("p   pause / resume the solver"),
        Line::from("v   cycle the map: depth, speed, terrain"),
        Line::from("?   this help"),
        Line::from(""),
        Line::from("The map is the whole terrain, north up, scaled to the"),
        Line::from("panel; the ramp ' .:-=+*#%@' runs from low to high."),
        Line::from("Resume a stopped run: freshet run --resume RUN_DIR"),
    ];
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(text).block(Block::default().borders(Borders::ALL).title(" help ")),
        r,
    );
}
