//! The depth map: a field drawn in ASCII (a ramp of characters), scaled to the panel, with colour
//! where the terminal has it.

use super::state::MapMode;
use crate::run::mapfile::MapLayers;
use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::{Color, Style};
use ratatui::widgets::Widget;

/// Light to dense.
pub const RAMP: &[u8] = b" .:-=+*#%@";

pub struct MapWidget<'a> {
    pub map: &'a MapLayers,
    pub mode: MapMode,
    pub colour: bool,
}

/// The value range a layer is drawn over: (low, high).
pub fn range(map: &MapLayers, mode: MapMode) -> (f32, f32) {
    let layer = layer(map, mode);
    let (lo, hi) = layer
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    match mode {
        MapMode::Depth | MapMode::Speed => (0.0, hi.max(1e-6)),
        MapMode::Terrain => (lo, hi.max(lo + 1e-6)),
    }
}

fn layer(map: &MapLayers, mode: MapMode) -> &[f32] {
    match mode {
        MapMode::Depth => &map.depth,
        MapMode::Speed => &map.speed,
        MapMode::Terrain => &map.terrain,
    }
}

fn colour(mode: MapMode, level: usize) -> Color {
    let n = RAMP.len() - 1;
    let band = (level * 4).div_ceil(n.max(1)).min(4);
    match mode {
        MapMode::Depth => [
            Color::Reset,
            Color::Cyan,
            Color::LightBlue,
            Color::Blue,
            Color::Magenta,
        ][band],
        MapMode::Speed => [
            Color::Reset,
            Color::Green,
            Color::Yellow,
            Color::LightRed,
            Color::Red,
        ][band],
        MapMode::Terrain => [
            Color::DarkGray,
            Color::Green,
            Color::Yellow,
            Color::LightRed,
            Color::White,
        ][band],
    }
}

impl Widget for MapWidget<'_> {
    fn render(self, area: Rect, buf: &mut Buffer) {
        if area.width == 0 || area.height == 0 || self.map.nx == 0 || self.map.ny == 0 {
            return;
        }
        let (lo, hi) = range(self.map, self.mode);
        let layer = layer(self.map, self.mode);
        let n = RAMP.len() - 1;
        for row in 0..area.height {
            // Row 0 of the panel is the north edge.
            let j = self.map.ny
                - 1
                - ((row as usize * self.map.ny) / area.height as usize).min(self.map.ny - 1);
            for col in 0..area.width {
                let i = ((col as usize * self.map.nx) / area.width as usize).min(self.map.nx - 1);
                let v = layer[j * self.map.nx + i];
                let mut level =
                    (((v - lo) / (hi - lo)).clamp(0.0, 1.0) * n as f32).round() as usize;
                // Any water at all shows, however shallow.
                if self.mode != MapMode::Terrain && v > 0.0 && level == 0 && v > 1e-3 * hi {
                    level = 1;
                }
                let cell = &mut buf[(area.x + col, area.y + row)];
                cell.set_char(RAMP[level] as char);
                if self.colour {
                    cell.set_style(Style::default().fg(colour(self.mode, level)));
                }
            }
        }
    }
}
