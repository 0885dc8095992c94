//! Heatmaps: a matrix as a grid of shaded cells with their values printed, drawn with the raster, text
//! and colour primitives of [`super`].

use super::{outline, text_centered, text_h, text_w, Image, BLACK, NO_DATA, PAD, TEXT_SCALE, TITLE_SCALE, WHITE};
use std::path::Path;

/// Cells without a finite value (NaN or a short row): distinct from the white of the minimum.
const MISSING_CELL: [u8; 3] = [235, 235, 235];
const CELL_BORDER: [u8; 3] = [200, 200, 200];
/// The dark end of the heatmap ramp (the darkest blue of the common "Blues" colour map).
const HEAT_DARK: [u8; 3] = [8, 48, 107];

/// A matrix drawn as a grid of cells shaded from white (the smaller of 0 and the smallest value) to
/// dark blue (the largest value), each with its value printed: made for confusion matrices, where
/// shading from 0 keeps a cell's darkness proportional to its count. Rows run top to bottom (the
/// y label names them, e.g. "true class"), columns left to right (the x label, e.g. "predicted").
/// The image size follows from the matrix and the labels.
#[derive(Clone, Debug, PartialEq)]
pub struct Heatmap {
    pub title: String,
    /// Names the columns; drawn centred above them.
    pub x_label: String,
    /// Names the rows; drawn in the top-left corner, above the row labels.
    pub y_label: String,
    /// One per row; missing ones default to the row index.
    pub row_labels: Vec<String>,
    /// One per column; missing ones default to the column index.
    pub col_labels: Vec<String>,
    /// `values[row][col]`; rows may be ragged (missing cells are drawn grey, as are NaN values).
    pub values: Vec<Vec<f64>>,
}

/// Pixel geometry of a [`Heatmap`], shared by rendering and [`Heatmap::cell_rect`].
struct HeatLayout {
    rows: usize,
    cols: usize,
    grid_left: i64,
    grid_top: i64,
    cell_w: i64,
    cell_h: i64,
    width: i64,
    height: i64,
    /// Top of the line holding the column labels (and the y label).
    header_y: i64,
    /// Top of the line holding the x label.
    x_label_y: i64,
}

/// A cell's value as printed: integers (counts) without decimals.
fn cell_text(v: f64) -> String {
    if !v.is_finite() {
        String::new()
    } else if v.fract() == 0.0 && v.abs() < 1e9 {
        format!("{v:.0}")
    } else if v.abs() >= 1e4 || v.abs() < 1e-3 {
        format!("{v:.2e}")
    } else {
        format!("{v:.2}")
    }
}

fn lerp_color(a: [u8; 3], b: [u8; 3], t: f64) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0);
    let mix = |i: usize| (f64::from(a[i]) + (f64::from(b[i]) - f64::from(a[i])) * t).round() as u8;
    [mix(0), mix(1), mix(2)]
}

impl Heatmap {
    /// A heatmap of `values` with index labels ("0", "1", ...) for rows and columns.
    pub fn new(title: impl Into<String>, x_label: impl Into<String>, y_label: impl Into<String>, values: Vec<Vec<f64>>) -> Self {
        let cols = values.iter().map(Vec::len).max().unwrap_or(0);
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            row_labels: (0..values.len()).map(|i| i.to_string()).collect(),
            col_labels: (0..cols).map(|j| j.to_string()).collect(),
            values,
        }
    }

    fn row_label(&self, i: usize) -> String {
        self.row_labels.get(i).cloned().unwrap_or_else(|| i.to_string())
    }

    fn col_label(&self, j: usize) -> String {
        self.col_labels.get(j).cloned().unwrap_or_else(|| j.to_string())
    }

    fn value(&self, row: usize, col: usize) -> f64 {
        self.values.get(row).and_then(|r| r.get(col)).copied().unwrap_or(f64::NAN)
    }

    fn layout(&self) -> HeatLayout {
        let th = text_h(TEXT_SCALE);
        let rows = self.values.len();
        let cols = self.values.iter().map(Vec::len).max().unwrap_or(0);
        let value_w = self.values.iter().flatten().map(|&v| text_w(&cell_text(v), TEXT_SCALE)).max().unwrap_or(0);
        let col_label_w = (0..cols).map(|j| text_w(&self.col_label(j), TEXT_SCALE)).max().unwrap_or(0);
        let cell_w = 44.max(value_w + 12).max(col_label_w + 8);
        let cell_h = 28;
        let row_label_w = (0..rows).map(|i| text_w(&self.row_label(i), TEXT_SCALE)).max().unwrap_or(0);
        let grid_left = PAD + row_label_w.max(text_w(&self.y_label, TEXT_SCALE)) + PAD;
        let title_h = if self.title.is_empty() { 0 } else { text_h(TITLE_SCALE) + PAD };
        let x_label_y = PAD + title_h;
        let header_y = x_label_y + th + 6;
        let grid_top = header_y + th + 6;
        // An empty matrix still gets one cell's worth of room, for the "no data" note.
        let grid_w = (cols as i64 * cell_w).max(120);
        let grid_h = (rows as i64 * cell_h).max(cell_h);
        let width = (grid_left + grid_w + PAD)
            .max(2 * PAD + text_w(&self.title, TITLE_SCALE))
            .max(grid_left + text_w(&self.x_label, TEXT_SCALE) + PAD);
        let height = grid_top + grid_h + PAD;
        HeatLayout { rows, cols, grid_left, grid_top, cell_w, cell_h, width, height, header_y, x_label_y }
    }

    /// The cell at `row`, `col` as `(x, y, width, height)` in pixels, its 1 px border included;
    /// `None` outside the matrix.
    pub fn cell_rect(&self, row: usize, col: usize) -> Option<(u32, u32, u32, u32)> {
        let l = self.layout();
        (row < l.rows && col < l.cols).then(|| {
            let (x, y) = (l.grid_left + col as i64 * l.cell_w, l.grid_top + row as i64 * l.cell_h);
            (x as u32, y as u32, l.cell_w as u32, l.cell_h as u32)
        })
    }

    /// Draws the heatmap; its size follows from the matrix and the labels.
    pub fn render(&self) -> Image {
        let l = self.layout();
        let th = text_h(TEXT_SCALE);
        let mut img = Image::new(l.width as u32, l.height as u32, WHITE);
        let grid_w = l.cols as i64 * l.cell_w;

        if !self.title.is_empty() {
            text_centered(&mut img, l.width / 2, PAD, &self.title, TITLE_SCALE, BLACK);
        }
        text_centered(&mut img, l.grid_left + grid_w.max(120) / 2, l.x_label_y, &self.x_label, TEXT_SCALE, BLACK);
        img.draw_text(PAD, l.header_y, &self.y_label, TEXT_SCALE, BLACK);
        for j in 0..l.cols {
            text_centered(
                &mut img,
                l.grid_left + j as i64 * l.cell_w + l.cell_w / 2,
                l.header_y,
                &self.col_label(j),
                TEXT_SCALE,
                BLACK,
            );
        }

        // Shade from min(0, smallest) to the largest finite value.
        let finite = self.values.iter().flatten().copied().filter(|v| v.is_finite());
        let (lo, hi) = finite.fold((0.0_f64, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
        for i in 0..l.rows {
            let y = l.grid_top + i as i64 * l.cell_h;
            let label = self.row_label(i);
            img.draw_text(l.grid_left - PAD - text_w(&label, TEXT_SCALE), y + (l.cell_h - th) / 2, &label, TEXT_SCALE, BLACK);
            for j in 0..l.cols {
                let x = l.grid_left + j as i64 * l.cell_w;
                let v = self.value(i, j);
                let t = if hi > lo { (v - lo) / (hi - lo) } else { 0.0 };
                let fill = if v.is_finite() { lerp_color(WHITE, HEAT_DARK, t) } else { MISSING_CELL };
                img.fill_rect(x, y, l.cell_w, l.cell_h, fill);
                // Border on the shared edges: each cell draws its own box one pixel larger.
                outline(&mut img, x, y, l.cell_w + 1, l.cell_h + 1, CELL_BORDER);
                // Dark text on light cells, white on dark ones.
                let ink = if t < 0.55 { BLACK } else { WHITE };
                text_centered(&mut img, x + l.cell_w / 2, y + (l.cell_h - th) / 2, &cell_text(v), TEXT_SCALE, ink);
            }
        }
        if l.rows == 0 || l.cols == 0 {
            text_centered(&mut img, l.grid_left + 60, l.grid_top + (l.cell_h - th) / 2, "no data", TEXT_SCALE, NO_DATA);
        }
        img
    }

    /// Renders and writes the heatmap atomically (see [`Image::save_png`]).
    pub fn save_png(&self, path: &Path) -> anyhow::Result<()> {
        self.render().save_png(path)
    }
}
