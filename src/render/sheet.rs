//! Contact sheets: rendered frames tiled in a grid, each with a caption under it (DejaVu Sans,
//! embedded, so IPA and SAMPA captions render on any machine).

use std::path::Path;

use image::{Rgb, RgbImage, RgbaImage};
use plotters::prelude::*;

/// Height of a caption strip under each cell, in pixels.
pub const CAPTION_PX: u32 = 22;

/// Tiles `cells` (caption, image; all the same size) in rows of `columns`, with a title strip
/// on top, and writes a PNG to `path`.
pub fn contact_sheet(
    title: &str,
    cells: &[(String, RgbaImage)],
    columns: usize,
    path: &Path,
) -> Result<(), String> {
    let Some((_, first)) = cells.first() else {
        return Err("a contact sheet needs at least one image".into());
    };
    let (w, h) = first.dimensions();
    if cells.iter().any(|(_, i)| i.dimensions() != (w, h)) {
        return Err("the images of a contact sheet must all be the same size".into());
    }
    let columns = columns.clamp(1, cells.len());
    let rows = cells.len().div_ceil(columns);
    let top = CAPTION_PX + 6;
    let (sw, sh) = (w * columns as u32, top + rows as u32 * (h + CAPTION_PX));
    let mut sheet = RgbImage::from_pixel(sw, sh, Rgb([255, 255, 255]));
    for (k, (_, img)) in cells.iter().enumerate() {
        let (x0, y0) = (
            (k % columns) as u32 * w,
            top + (k / columns) as u32 * (h + CAPTION_PX),
        );
        for (x, y, p) in img.enumerate_pixels() {
            sheet.put_pixel(x0 + x, y0 + y, Rgb([p[0], p[1], p[2]]));
        }
    }
    crate::phonetics::plot::register_font();
    {
        let mut buf = sheet.as_flat_samples_mut();
        let backend = BitMapBackend::with_buffer(buf.as_mut_slice(), (sw, sh));
        let root = backend.into_drawing_area();
        let err = |e: &dyn std::fmt::Display| format!("cannot draw the captions: {e}");
        let style = ("sans-serif", 16).into_font().color(&BLACK);
        root.draw(&Text::new(title.to_string(), (6, 5), style.clone()))
            .map_err(|e| err(&e))?;
        for (k, (caption, _)) in cells.iter().enumerate() {
            let (x0, y0) = (
                (k % columns) as u32 * w,
                top + (k / columns) as u32 * (h + CAPTION_PX) + h,
            );
            root.draw(&Text::new(
                caption.clone(),
                (x0 as i32 + 6, y0 as i32 + 3),
                style.clone(),
            ))
            .map_err(|e| err(&e))?;
        }
        root.present().map_err(|e| err(&e))?;
    }
    sheet
        .save(path)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}
