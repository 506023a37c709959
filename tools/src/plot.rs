//! Small PNG charts (line charts and histograms) with no font or system dependency: axes, a
//! grid, tick labels and a legend drawn with a built-in 3×5 pixel font. Used for the trainer's
//! loss curves and the rt-tests histograms.
//!
//! ```
//! use dgv_tools::plot::{Chart, Series};
//! let chart = Chart::new("loss", "epoch", "nll")
//!     .series(Series::line("train", vec![(0.0, 3.0), (1.0, 2.0), (2.0, 1.5)]));
//! let png = chart.to_png(320, 200);
//! assert_eq!(&png[1..4], b"PNG");
//! ```

/// One data series.
#[derive(Debug, Clone)]
pub struct Series {
    /// Legend name.
    pub name: String,
    /// Points (x, y); for bars, x is the bin's left edge.
    pub points: Vec<(f64, f64)>,
    /// Bars of this width instead of a line.
    pub bar_width: Option<f64>,
}

impl Series {
    /// A polyline.
    pub fn line(name: &str, points: Vec<(f64, f64)>) -> Self {
        Self {
            name: name.into(),
            points,
            bar_width: None,
        }
    }

    /// Bars (a histogram): `points` are (bin left edge, count).
    pub fn bars(name: &str, points: Vec<(f64, f64)>, width: f64) -> Self {
        Self {
            name: name.into(),
            points,
            bar_width: Some(width),
        }
    }
}

/// A chart with a title, axis names and series.
#[derive(Debug, Clone)]
pub struct Chart {
    title: String,
    x_label: String,
    y_label: String,
    series: Vec<Series>,
    log_y: bool,
}

const PALETTE: [[u8; 3]; 6] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
];

/// 3×5 glyphs, one row per entry, bit 2 = left column.
fn glyph(c: char) -> [u8; 5] {
    match c.to_ascii_lowercase() {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 3, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        'a' => [2, 5, 7, 5, 5],
        'b' => [6, 5, 6, 5, 6],
        'c' => [3, 4, 4, 4, 3],
        'd' => [6, 5, 5, 5, 6],
        'e' => [7, 4, 6, 4, 7],
        'f' => [7, 4, 6, 4, 4],
        'g' => [3, 4, 5, 5, 3],
        'h' => [5, 5, 7, 5, 5],
        'i' => [7, 2, 2, 2, 7],
        'j' => [1, 1, 1, 5, 2],
        'k' => [5, 5, 6, 5, 5],
        'l' => [4, 4, 4, 4, 7],
        'm' => [5, 7, 7, 5, 5],
        'n' => [6, 5, 5, 5, 5],
        'o' => [2, 5, 5, 5, 2],
        'p' => [6, 5, 6, 4, 4],
        'q' => [2, 5, 5, 6, 3],
        'r' => [6, 5, 6, 5, 5],
        's' => [3, 4, 2, 1, 6],
        't' => [7, 2, 2, 2, 2],
        'u' => [5, 5, 5, 5, 7],
        'v' => [5, 5, 5, 5, 2],
        'w' => [5, 5, 7, 7, 5],
        'x' => [5, 5, 2, 5, 5],
        'y' => [5, 5, 2, 2, 2],
        'z' => [7, 1, 2, 4, 7],
        '.' => [0, 0, 0, 0, 2],
        '-' => [0, 0, 7, 0, 0],
        '+' => [0, 2, 7, 2, 0],
        '_' => [0, 0, 0, 0, 7],
        ':' => [0, 2, 0, 2, 0],
        '/' => [1, 1, 2, 4, 4],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        '%' => [5, 1, 2, 4, 5],
        '=' => [0, 7, 0, 7, 0],
        'µ' => [5, 5, 5, 6, 4],
        _ => [0; 5],
    }
}

struct Canvas {
    width: usize,
    height: usize,
    pixels: Vec<u8>,
}

impl Canvas {
    fn new(width: usize, height: usize) -> Self {
        Self {
            width,
            height,
            pixels: vec![255; width * height * 3],
        }
    }

    fn set(&mut self, x: i64, y: i64, color: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            let i = (y as usize * self.width + x as usize) * 3;
            self.pixels[i..i + 3].copy_from_slice(&color);
        }
    }

    fn line(&mut self, (x0, y0): (i64, i64), (x1, y1): (i64, i64), color: [u8; 3]) {
        let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
        let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
        let (mut x, mut y, mut err) = (x0, y0, dx + dy);
        loop {
            self.set(x, y, color);
            if x == x1 && y == y1 {
                break;
            }
            let e2 = 2 * err;
            if e2 >= dy {
                err += dy;
                x += sx;
            }
            if e2 <= dx {
                err += dx;
                y += sy;
            }
        }
    }

    fn rect(&mut self, x0: i64, y0: i64, x1: i64, y1: i64, color: [u8; 3]) {
        for y in y0.min(y1)..=y0.max(y1) {
            for x in x0.min(x1)..=x0.max(x1) {
                self.set(x, y, color);
            }
        }
    }

    /// Text at scale 2 (6×10 px per glyph, 8 px advance).
    fn text(&mut self, x: i64, y: i64, s: &str, color: [u8; 3]) {
        for (k, c) in s.chars().enumerate() {
            let g = glyph(c);
            for (row, bits) in g.iter().enumerate() {
                for col in 0..3 {
                    if bits & (4 >> col) != 0 {
                        let px = x + k as i64 * 8 + col * 2;
                        let py = y + row as i64 * 2;
                        self.rect(px, py, px + 1, py + 1, color);
                    }
                }
            }
        }
    }
}

fn text_width(s: &str) -> i64 {
    s.chars().count() as i64 * 8
}

fn tick_label(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e5).contains(&a) {
        format!("{v:.1e}")
    } else if a >= 100.0 || v.fract() == 0.0 {
        format!("{v:.0}")
    } else if a >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

impl Chart {
    /// An empty chart.
    pub fn new(title: &str, x_label: &str, y_label: &str) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series: Vec::new(),
            log_y: false,
        }
    }

    /// Adds a series.
    pub fn series(mut self, s: Series) -> Self {
        self.series.push(s);
        self
    }

    /// Logarithmic y axis (values ≤ 0 are left out).
    pub fn log_y(mut self, on: bool) -> Self {
        self.log_y = on;
        self
    }

    /// Renders an RGB PNG of `width × height` pixels.
    pub fn to_png(&self, width: usize, height: usize) -> Vec<u8> {
        let mut c = Canvas::new(width, height);
        let (left, right, top, bottom) = (80i64, width as i64 - 20, 36i64, height as i64 - 44);
        let fy = |y: f64| if self.log_y { y.log10() } else { y };
        let points = self
            .series
            .iter()
            .flat_map(|s| {
                let w = s.bar_width.unwrap_or(0.0);
                s.points
                    .iter()
                    .flat_map(move |&(x, y)| [(x, y), (x + w, y)])
                    .chain(s.bar_width.map(|_| (s.points.first().map_or(0.0, |p| p.0), 0.0)))
            })
            .filter(|&(x, y)| x.is_finite() && y.is_finite() && (!self.log_y || y > 0.0));
        let (mut x_min, mut x_max, mut y_min, mut y_max) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for (x, y) in points {
            let y = fy(y);
            x_min = x_min.min(x);
            x_max = x_max.max(x);
            y_min = y_min.min(y);
            y_max = y_max.max(y);
        }
        if x_min > x_max {
            (x_min, x_max, y_min, y_max) = (0.0, 1.0, 0.0, 1.0);
        }
        if x_max - x_min < 1e-12 {
            x_max = x_min + 1.0;
        }
        if y_max - y_min < 1e-12 {
            y_max = y_min + 1.0;
        }
        let pad = (y_max - y_min) * 0.05;
        let (y_min, y_max) = (y_min - pad, y_max + pad);
        let px = |x: f64| left + ((x - x_min) / (x_max - x_min) * (right - left) as f64).round() as i64;
        let py = |y: f64| bottom - ((fy(y) - y_min) / (y_max - y_min) * (bottom - top) as f64).round() as i64;
        let grey = [220, 220, 220];
        let black = [0, 0, 0];
        for i in 0..=5 {
            let gy = bottom - (bottom - top) * i / 5;
            c.line((left, gy), (right, gy), grey);
            let v = y_min + (y_max - y_min) * i as f64 / 5.0;
            let label = tick_label(if self.log_y { 10f64.powf(v) } else { v });
            c.text(left - 6 - text_width(&label), gy - 5, &label, black);
            let gx = left + (right - left) * i / 5;
            c.line((gx, top), (gx, bottom), grey);
            let label = tick_label(x_min + (x_max - x_min) * i as f64 / 5.0);
            c.text(gx - text_width(&label) / 2, bottom + 6, &label, black);
        }
        c.line((left, top), (left, bottom), black);
        c.line((left, bottom), (right, bottom), black);
        c.text(left, 8, &self.title, black);
        c.text(
            (left + right) / 2 - text_width(&self.x_label) / 2,
            bottom + 24,
            &self.x_label,
            black,
        );
        c.text(4, top - 14, &self.y_label, black);
        for (k, s) in self.series.iter().enumerate() {
            let color = PALETTE[k % PALETTE.len()];
            let valid: Vec<(f64, f64)> = s
                .points
                .iter()
                .copied()
                .filter(|&(x, y)| x.is_finite() && y.is_finite() && (!self.log_y || y > 0.0))
                .collect();
            match s.bar_width {
                Some(w) => {
                    let base = if self.log_y {
                        10f64.powf(y_min)
                    } else {
                        0f64.clamp(y_min, y_max)
                    };
                    for &(x, y) in &valid {
                        c.rect(px(x), py(y), (px(x + w) - 1).max(px(x)), py(base), color);
                    }
                }
                None => {
                    for pair in valid.windows(2) {
                        c.line(
                            (px(pair[0].0), py(pair[0].1)),
                            (px(pair[1].0), py(pair[1].1)),
                            color,
                        );
                    }
                    if valid.len() == 1 {
                        let (x, y) = (px(valid[0].0), py(valid[0].1));
                        c.rect(x - 1, y - 1, x + 1, y + 1, color);
                    }
                }
            }
            let ly = top + 6 + 16 * k as i64;
            let lx = right - 12 - text_width(&s.name) - 16;
            c.rect(lx, ly, lx + 10, ly + 9, color);
            c.text(lx + 16, ly, &s.name, black);
        }
        let mut out = Vec::new();
        {
            let mut encoder = png::Encoder::new(&mut out, width as u32, height as u32);
            encoder.set_color(png::ColorType::Rgb);
            encoder.set_depth(png::BitDepth::Eight);
            let mut writer = encoder.write_header().expect("png header into memory");
            writer.write_image_data(&c.pixels).expect("png data into memory");
        }
        out
    }
}
