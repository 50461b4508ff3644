//! The colour bar's numbers, drawn into a frame on the host (a 3 × 5 pixel font, scaled with
//! the frame) so that a figure says what its colours mean without a font library.

use super::ColourBy;

/// Rows of a glyph, top first, three bits each (4 = left column).
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        'e' => [7, 4, 7, 4, 7],
        'm' => [0, 7, 7, 5, 5],
        's' => [3, 4, 2, 1, 6],
        '/' => [1, 1, 2, 4, 4],
        _ => [0; 5],
    }
}

/// A value as the bar labels it: three significant figures, exponent form outside 0.01 … 1e4.
pub fn format_value(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if (1e-2..1e4).contains(&v.abs()) {
        let digits = (2 - v.abs().log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.digits$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{v:.2e}")
    }
}

/// Where the composite draws the colour bar: x0, x1, y0 (top), y1 (bottom), in pixels.
pub fn bar_rect(width: u32, height: u32) -> (f64, f64, f64, f64) {
    let (w, h) = (width as f64, height as f64);
    let x0 = w - (0.06 * h).max(14.0);
    (x0, x0 + (0.025 * h).max(6.0), 0.2 * h, 0.8 * h)
}

/// Writes `text` with its right edge at `right` and its middle at `mid_y`, black on a white box.
fn draw_text(rgba: &mut [u8], width: u32, height: u32, text: &str, right: f64, mid_y: f64) {
    let s = ((height as f64 / 180.0).round() as i64).max(1);
    let n = text.chars().count() as i64;
    let (tw, th) = (n * 4 * s - s, 5 * s);
    let (x0, y0) = (right as i64 - tw, mid_y as i64 - th / 2);
    let mut put = |x: i64, y: i64, v: u8| {
        if x >= 0 && y >= 0 && x < width as i64 && y < height as i64 {
            let k = 4 * (y as usize * width as usize + x as usize);
            rgba[k..k + 3].fill(v);
        }
    };
    for y in y0 - s..y0 + th + s {
        for x in x0 - s..x0 + tw + s {
            put(x, y, 255);
        }
    }
    for (i, c) in text.chars().enumerate() {
        for (r, bits) in glyph(c).iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for dy in 0..s {
                        for dx in 0..s {
                            let x = x0 + (i as i64 * 4 + col) * s + dx;
                            put(x, y0 + r as i64 * s + dy, 0);
                        }
                    }
                }
            }
        }
    }
}

/// Labels the colour bar of a frame coloured `by` over `range`: its top, middle and bottom.
pub fn label_colour_bar(rgba: &mut [u8], width: u32, height: u32, by: ColourBy, range: [f64; 2]) {
    let unit = match by {
        ColourBy::Water => return,
        ColourBy::Depth => " m",
        ColourBy::Speed => " m/s",
    };
    let (x0, _, y0, y1) = bar_rect(width, height);
    let gap = (height as f64 / 90.0).max(3.0);
    for (f, y) in [(1.0, y0), (0.5, 0.5 * (y0 + y1)), (0.0, y1)] {
        let v = range[0] + f * (range[1] - range[0]);
        let text = format!("{}{unit}", format_value(v));
        draw_text(rgba, width, height, &text, x0 - gap, y);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_labelled_with_three_significant_figures() {
        assert_eq!(format_value(0.0), "0");
        assert_eq!(format_value(1.25), "1.25");
        assert_eq!(format_value(0.5), "0.5");
        assert_eq!(format_value(12.345), "12.3");
        assert_eq!(format_value(250.0), "250");
        assert_eq!(format_value(0.001234), "1.23e-3");
        assert!(
            glyph('7') != glyph('1')
                && "0123456789.-+ems/"
                    .chars()
                    .all(|c| c == ' ' || glyph(c) != [0; 5])
        );
    }

    #[test]
    fn labels_are_drawn_left_of_the_bar_and_only_for_a_colour_field() {
        let (w, h) = (320, 180);
        let mut px = vec![128u8; (w * h * 4) as usize];
        label_colour_bar(&mut px, w, h, ColourBy::Water, [0.0, 1.0]);
        assert!(px.iter().all(|&v| v == 128));
        label_colour_bar(&mut px, w, h, ColourBy::Depth, [0.0, 2.5]);
        let (x0, ..) = bar_rect(w, h);
        let changed: Vec<u32> = (0..w * h)
            .filter(|k| px[4 * *k as usize] != 128)
            .map(|k| k % w)
            .collect();
        assert!(!changed.is_empty() && changed.iter().all(|&x| (x as f64) < x0));
    }
}
