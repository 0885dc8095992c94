//! The PNG plotting module: raster layout, axis mapping, ticks, font, file output, heatmaps.

use std::fs::File;
use std::io::BufReader;
use std::path::PathBuf;

use simtwin::io::font;
use simtwin::io::plot::{nice_ticks, palette, Heatmap, Image, LinePlot, Scale, Series};

const WHITE: [u8; 3] = [255, 255, 255];
const BLACK: [u8; 3] = [0, 0, 0];

/// Pixels of exactly `color` in the inclusive rectangle.
fn count_color(img: &Image, color: [u8; 3], (x0, y0, x1, y1): (i64, i64, i64, i64)) -> usize {
    let mut n = 0;
    for y in y0.max(0)..=y1.min(img.height as i64 - 1) {
        for x in x0.max(0)..=x1.min(img.width as i64 - 1) {
            n += usize::from(img.pixel(x as u32, y as u32) == color);
        }
    }
    n
}

/// A fresh, empty directory under the system temp dir, unique to this test and process.
fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("simtwin-plot-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Flat line at y = 1 over x = 0..4 with the point at x = 2 set to `mid`, plus a rising second series.
fn two_series_plot(mid: f64) -> LinePlot {
    let mut plot = LinePlot::new("two series", "step", "return");
    plot.width = 640;
    plot.height = 400;
    plot.series.push(Series::new("flat", vec![(0.0, 1.0), (1.0, 1.0), (2.0, mid), (3.0, 1.0), (4.0, 1.0)], palette(0)));
    let ramp = (0..=40).map(|i| (f64::from(i) * 0.1, 2.0 + f64::from(i) * 0.05)).collect();
    plot.series.push(Series::new("ramp", ramp, palette(1)));
    plot
}

#[test]
fn two_series_render_at_size_in_their_colours_and_nan_splits_the_line() {
    let plot = two_series_plot(f64::NAN);
    let img = plot.render();
    assert_eq!((img.width, img.height), (640, 400));
    assert_eq!(img.rgb.len(), 640 * 400 * 3);

    let frame = plot.frame();
    let area = (frame.left, frame.top, frame.right, frame.bottom);
    // Both lines span most of the plot width at 2 px: hundreds of pixels each.
    for color in [palette(0), palette(1)] {
        let n = count_color(&img, color, area);
        assert!(n > 500, "only {n} pixels of {color:?} in the plot area");
    }
    let white = count_color(&img, WHITE, (0, 0, 639, 399));
    assert!(white as f64 > 0.8 * 640.0 * 400.0, "background mostly white: {white} white pixels");

    // The NaN at x = 2 removes the segments 1..2 and 2..3: nothing of that colour between x = 1 and 3.
    let (x1, y1) = frame.to_pixel(1.0, 1.0);
    let (x3, _) = frame.to_pixel(3.0, 1.0);
    assert!(x3 - x1 > 100.0, "the gap should be wide enough to check: {x1}..{x3}");
    let band = (x1 as i64 + 3, frame.top, x3 as i64 - 3, frame.bottom);
    assert_eq!(count_color(&img, palette(0), band), 0, "line drawn across the NaN");
    // The line is there on either side of the gap, at the height of y = 1.
    let row = (y1.round() as i64 - 2, y1.round() as i64 + 2);
    assert!(count_color(&img, palette(0), (frame.left, row.0, x1 as i64, row.1)) > 50);
    assert!(count_color(&img, palette(0), (x3 as i64, row.0, frame.right, row.1)) > 50);

    // Control: with a finite middle point the same band is crossed, so the check above can fail.
    let joined = two_series_plot(1.0).render();
    assert!(count_color(&joined, palette(0), band) > 100);
}

#[test]
fn log_x_axis_spaces_decades_equally_and_ignores_non_positive_x() {
    let mut plot = LinePlot::new("throughput", "environments", "steps/s");
    plot.x_scale = Scale::Log10;
    // x = 0 and x = -5 cannot be placed on a log axis: skipped, and they must not widen the range.
    let points = vec![(1.0, 10.0), (0.0, 11.0), (10.0, 20.0), (-5.0, 25.0), (100.0, 30.0), (1000.0, 40.0)];
    plot.series.push(Series { markers: true, ..Series::new("cpu", points, palette(2)) });
    let frame = plot.frame();
    let xs: Vec<f64> = [1.0, 10.0, 100.0, 1000.0].iter().map(|&x| frame.to_pixel(x, 20.0).0).collect();
    let gaps: Vec<f64> = xs.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(gaps.iter().all(|&g| g > 100.0), "decades should be far apart: {xs:?}");
    for g in &gaps {
        assert!((g - gaps[0]).abs() <= 2.0, "decades not equally spaced: {xs:?}");
    }
    // The axis spans exactly the decades 1..1000 (up to the few pixels kept clear of the border).
    assert!((xs[0] - frame.left as f64).abs() <= 8.0 && (xs[3] - frame.right as f64).abs() <= 8.0, "{xs:?} vs {frame:?}");
    assert_eq!(frame.x_ticks(), &[1.0, 10.0, 100.0, 1000.0]);
    assert!(frame.to_pixel(0.0, 20.0).0.is_nan(), "x = 0 has no place on a log axis");
    // And it renders, markers and all, with the series visible.
    let img = plot.render();
    assert!(count_color(&img, palette(2), (frame.left, frame.top, frame.right, frame.bottom)) > 300);
}

#[test]
fn nice_ticks_use_1_2_5_steps_and_cover_the_range() {
    let ticks = nice_ticks(0.0, 0.97, 6);
    let expected = [0.0, 0.2, 0.4, 0.6, 0.8, 1.0];
    assert_eq!(ticks.len(), expected.len(), "{ticks:?}");
    for (t, e) in ticks.iter().zip(expected) {
        assert!((t - e).abs() < 1e-12, "{ticks:?}");
    }

    let ranges =
        [(0.0, 0.97), (-3.2, 47.0), (1e-3, 2.3e-3), (950.0, 1e6), (-1.0, 1.0), (0.1, 0.1000001), (-7e9, -3e9), (5.0, 2.0)];
    for (lo, hi) in ranges {
        for max_ticks in 3..=10 {
            let t = nice_ticks(lo, hi, max_ticks);
            let ctx = format!("nice_ticks({lo}, {hi}, {max_ticks}) = {t:?}");
            assert!(t.len() >= 2 && t.len() <= max_ticks, "{ctx}");
            let step = t[1] - t[0];
            let mantissa = step / 10f64.powf(step.log10().floor());
            assert!([1.0, 2.0, 5.0, 10.0].iter().any(|m| (mantissa - m).abs() < 1e-6), "step {step}: {ctx}");
            for w in t.windows(2) {
                assert!(((w[1] - w[0]) - step).abs() <= 1e-6 * step, "uneven: {ctx}");
            }
            let slack = 1e-9 * step;
            assert!(t[0] <= lo.min(hi) + slack && *t.last().unwrap() >= lo.max(hi) - slack, "does not cover: {ctx}");
        }
    }
    assert_eq!(nice_ticks(2.5, 2.5, 5), vec![2.5]);
    assert!(nice_ticks(f64::NAN, 1.0, 5).is_empty());
}

#[test]
fn font_draws_every_printable_ascii_char_and_tells_look_alikes_apart() {
    let render = |c: char| {
        let mut img = Image::new(font::ADVANCE * 2, (font::GLYPH_HEIGHT + 1) * 2, WHITE);
        img.draw_text(0, 0, &c.to_string(), 2, BLACK);
        img
    };
    for code in 32u8..=126 {
        let c = char::from(code);
        let lit = count_color(&render(c), BLACK, (0, 0, 100, 100));
        if c == ' ' {
            assert_eq!(lit, 0, "space should be blank");
        } else {
            assert!(lit > 0, "{c:?} draws nothing");
            assert_eq!(lit % 4, 0, "{c:?}: every font pixel is a 2x2 square at scale 2");
        }
        assert!(font::glyph(c).iter().all(|&row| row < 1 << font::GLYPH_WIDTH), "{c:?} wider than the cell");
    }
    for (a, b) in [('0', 'O'), ('1', 'l'), ('1', 'I'), ('l', 'I'), ('5', 'S'), ('8', 'B')] {
        assert_ne!(font::glyph(a), font::glyph(b), "{a:?} and {b:?} look the same");
        assert!(render(a) != render(b));
    }
    // Non-ASCII falls back to '?', visibly.
    assert_eq!(font::glyph('é'), font::glyph('?'));
    assert_eq!(font::text_width("ab", 1), 11);
    assert_eq!(font::text_width("", 2), 0);
}

#[test]
fn save_png_round_trips_and_leaves_no_temporary_file() {
    let dir = scratch_dir("save");
    let path = dir.join("reward.png");
    let plot = two_series_plot(f64::NAN);
    plot.save_png(&path).unwrap();
    let names: Vec<String> =
        std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    assert_eq!(names, vec!["reward.png".to_string()], "exactly the figure, no .tmp left");

    let mut reader = png::Decoder::new(BufReader::new(File::open(&path).unwrap())).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (640, 400));
    assert_eq!((info.color_type, info.bit_depth), (png::ColorType::Rgb, png::BitDepth::Eight));
    let img = plot.render();
    assert!(buf[..info.buffer_size()] == img.rgb[..], "decoded pixels differ from the rendered ones");

    // Saving again replaces the file in place; an empty image is refused, not half-written.
    plot.save_png(&path).unwrap();
    assert!(Image::new(0, 0, WHITE).save_png(&dir.join("empty.png")).is_err());
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn empty_plots_still_draw_axes_and_say_no_data() {
    let mut with_empty_series = LinePlot::new("nothing yet", "step", "reward");
    with_empty_series.series.push(Series::new("empty", vec![], palette(0)));
    with_empty_series.series.push(Series::new("all nan", vec![(f64::NAN, 1.0), (2.0, f64::INFINITY)], palette(1)));
    let mut log_only_negative = LinePlot::new("", "x", "y");
    log_only_negative.y_scale = Scale::Log10;
    log_only_negative.series.push(Series::new("", vec![(1.0, -1.0), (2.0, 0.0)], palette(2)));
    for plot in [LinePlot::new("", "", ""), with_empty_series, log_only_negative] {
        let img = plot.render();
        let f = plot.frame();
        // The frame: black left and bottom axes along their whole length.
        assert_eq!(count_color(&img, BLACK, (f.left, f.top, f.left, f.bottom)), (f.bottom - f.top + 1) as usize);
        assert_eq!(count_color(&img, BLACK, (f.left, f.bottom, f.right, f.bottom)), (f.right - f.left + 1) as usize);
        assert!(f.x_ticks().len() >= 2 && f.y_ticks().len() >= 2, "ticks even without data: {f:?}");
        // "no data" in grey, in the middle of the plot area.
        let (cx, cy) = ((f.left + f.right) / 2, (f.top + f.bottom) / 2);
        assert!(count_color(&img, [120, 120, 120], (cx - 60, cy - 10, cx + 60, cy + 10)) > 50, "no 'no data' note");
        // No series pixels (the lower half: the legend, top right, shows the colours of labelled series).
        for c in [palette(0), palette(1), palette(2)] {
            assert_eq!(count_color(&img, c, (f.left, cy, f.right, f.bottom)), 0);
        }
    }
}

#[test]
fn heatmap_darkest_cell_holds_the_largest_value() {
    let values = vec![vec![5.0, 1.0, 0.0], vec![2.0, 9.0, 1.0], vec![0.0, 3.0, 4.0]];
    let mut map = Heatmap::new("confusion", "predicted", "true", values.clone());
    map.col_labels = vec!["open".into(), "closed".into(), "stuck".into()];
    let img = map.render();
    let (x, y, w, h) = map.cell_rect(2, 2).unwrap();
    assert!(x + w < img.width && y + h < img.height, "grid inside the image");
    assert!(map.cell_rect(3, 0).is_none());

    // Sample each cell's fill near its top-left corner, clear of the border and the printed value.
    let luminance = |c: [u8; 3]| 0.299 * f64::from(c[0]) + 0.587 * f64::from(c[1]) + 0.114 * f64::from(c[2]);
    let mut darkest = (f64::INFINITY, 0, 0);
    for (i, row) in values.iter().enumerate() {
        for (j, _) in row.iter().enumerate() {
            let (x, y, _, _) = map.cell_rect(i, j).unwrap();
            let l = luminance(img.pixel(x + 3, y + 3));
            if l < darkest.0 {
                darkest = (l, i, j);
            }
        }
    }
    assert_eq!((darkest.1, darkest.2), (1, 1), "darkest cell should hold 9");
    // Zero cells are white, and shading grows with the value.
    let fill = |i, j| map.cell_rect(i, j).map(|(x, y, _, _)| img.pixel(x + 3, y + 3)).unwrap();
    assert_eq!(fill(0, 2), WHITE);
    assert!(luminance(fill(0, 1)) > luminance(fill(1, 0)) && luminance(fill(1, 0)) > luminance(fill(0, 0)));
    // The value is printed in the dark cell (white on blue).
    let (x, y, w, h) = map.cell_rect(1, 1).unwrap();
    assert!(count_color(&img, WHITE, (i64::from(x) + 2, i64::from(y) + 2, i64::from(x + w) - 2, i64::from(y + h) - 2)) > 5);
}

#[test]
fn degenerate_inputs_render_at_the_requested_size() {
    let constant = Series::new("constant", vec![(3.0, 7.0), (3.0, 7.0)], palette(0));
    let huge =
        Series { markers: true, ..Series::new("huge", vec![(0.0, 1e300), (1.0, -1e300), (2.0, 0.5), (1e308, 0.5)], palette(1)) };
    let single = Series { markers: true, ..Series::new("single", vec![(1.0, 1.0)], palette(2)) };
    for (width, height) in [(0, 0), (1, 1), (50, 30), (800, 500)] {
        for (y_scale, y_range) in [(Scale::Linear, None), (Scale::Linear, Some((1.0, 0.0))), (Scale::Log10, Some((-1.0, 10.0)))] {
            for series in [vec![constant.clone()], vec![huge.clone()], vec![single.clone(), constant.clone()]] {
                let plot = LinePlot { width, height, y_scale, y_range, series, ..LinePlot::new("t", "x", "y") };
                let img = plot.render();
                assert_eq!((img.width, img.height, img.rgb.len()), (width, height, (width * height * 3) as usize));
            }
        }
    }
    // A single point with no line to join still shows (as a dot), and a constant series gets a range.
    let plot = LinePlot { series: vec![single.clone()], ..LinePlot::new("", "", "") };
    let f = plot.frame();
    assert!(count_color(&plot.render(), palette(2), (f.left, f.top, f.right, f.bottom)) >= 4);
    let plot = LinePlot { series: vec![Series { markers: false, ..single }], ..LinePlot::new("", "", "") };
    assert!(count_color(&plot.render(), palette(2), (f.left, f.top, f.right, f.bottom)) >= 4);
    let (_, py) = LinePlot { series: vec![constant], ..LinePlot::new("", "", "") }.to_pixel(3.0, 7.0);
    assert!(py > f.top as f64 + 20.0 && py < f.bottom as f64 - 20.0, "constant series mid-plot: {py}");
    // An empty or ragged heatmap renders too.
    let img = Heatmap::new("", "", "", vec![]).render();
    assert!(img.width > 0 && img.height > 0);
    let ragged = Heatmap::new("ragged", "b", "a", vec![vec![1.0], vec![2.0, f64::NAN, 3.0]]);
    assert!(ragged.cell_rect(0, 2).is_some());
    ragged.render();
}
