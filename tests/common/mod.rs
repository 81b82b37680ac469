//! What several test files share.

/// Pixels of the face (not the background) darker than a third of the face's median
/// luminance: the open mouth.
pub fn dark_pixels(img: &image::RgbaImage, background: [u8; 3]) -> usize {
    let lum =
        |p: &image::Rgba<u8>| 0.2126 * p[0] as f32 + 0.7152 * p[1] as f32 + 0.0722 * p[2] as f32;
    let face: Vec<f32> = img
        .pixels()
        .filter(|p| [p[0], p[1], p[2]] != background)
        .map(lum)
        .collect();
    let mut sorted = face.clone();
    sorted.sort_by(f32::total_cmp);
    let median = sorted[sorted.len() / 2];
    face.iter().filter(|&&l| l < median / 3.0).count()
}
