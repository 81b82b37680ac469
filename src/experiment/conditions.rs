//! Image conditions applied to rendered RGBA frames on the CPU: masks that hide part of the face
//! (the mouth, the lower face, the upper face) and a separable Gaussian blur.
//!
//! A mask is placed on the face's own landmarks when the renderer projects MPEG-4 feature points
//! (8.x lips, 9.x nose, 2.1 chin); otherwise on fractions of the face's bounding box in the image,
//! found as the pixels that differ from the background of the neutral frame. The mouth mask is
//! filled with the face's mean colour (a patch of skin: filled with the dark background it would
//! look like an open mouth); the half-face masks with the background.

use image::RgbaImage;

/// An axis-aligned rectangle in pixels, `x0 <= x < x1`, `y0 <= y < y1`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rect {
    pub x0: f32,
    pub y0: f32,
    pub x1: f32,
    pub y1: f32,
}

impl Rect {
    pub fn width(&self) -> f32 {
        self.x1 - self.x0
    }
    pub fn height(&self) -> f32 {
        self.y1 - self.y0
    }
}

/// Which part of the face is hidden.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Mask {
    None,
    /// An ellipse over the lips and the jaw's travel.
    Mouth,
    /// Everything below the base of the nose.
    LowerFace,
    /// Everything above the base of the nose.
    UpperFace,
}

impl Mask {
    pub fn name(self) -> &'static str {
        match self {
            Mask::None => "none",
            Mask::Mouth => "mouth",
            Mask::LowerFace => "lower-face",
            Mask::UpperFace => "upper-face",
        }
    }
    pub fn parse(s: &str) -> Result<Mask, String> {
        match s.trim() {
            "none" => Ok(Mask::None),
            "mouth" => Ok(Mask::Mouth),
            "lower-face" | "lower_face" => Ok(Mask::LowerFace),
            "upper-face" | "upper_face" => Ok(Mask::UpperFace),
            o => Err(format!(
                "mask `{o}` is not one of none, mouth, lower-face, upper-face"
            )),
        }
    }
}

/// Where the face is in the image, for placing masks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaceLayout {
    /// The whole head.
    pub face: Rect,
    /// The lips, with room for the jaw to open.
    pub mouth: Rect,
    /// Height of the base of the nose: the line between the upper and the lower face.
    pub nose_base_y: f32,
    /// Mean colour of the face (the fill of the mouth mask).
    pub skin: [u8; 3],
}

impl FaceLayout {
    /// From the bounding box of the face: the mouth spans 25–75 % of the width and 58–88 % of
    /// the height; the nose base is at 55 % (proportions of a front-view head down to the chin).
    pub fn from_bbox(face: Rect, skin: [u8; 3]) -> FaceLayout {
        let (w, h) = (face.width(), face.height());
        FaceLayout {
            face,
            mouth: Rect {
                x0: face.x0 + 0.25 * w,
                x1: face.x0 + 0.75 * w,
                y0: face.y0 + 0.58 * h,
                y1: face.y0 + 0.88 * h,
            },
            nose_base_y: face.y0 + 0.55 * h,
            skin,
        }
    }

    /// From projected MPEG-4 feature points: the mouth box covers the 8.x lip points with a
    /// margin (a quarter of the mouth's width, more below for the jaw), the nose base is the lowest
    /// 9.x point. Falls back to the box proportions for what the points do not give.
    pub fn from_points(face: Rect, skin: [u8; 3], points: &[(String, [f32; 2])]) -> FaceLayout {
        let mut layout = FaceLayout::from_bbox(face, skin);
        let lips: Vec<[f32; 2]> = points
            .iter()
            .filter(|(n, _)| n.starts_with("8."))
            .map(|(_, p)| *p)
            .collect();
        if lips.len() >= 2 {
            let x0 = lips.iter().map(|p| p[0]).fold(f32::INFINITY, f32::min);
            let x1 = lips.iter().map(|p| p[0]).fold(f32::NEG_INFINITY, f32::max);
            let y0 = lips.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min);
            let y1 = lips.iter().map(|p| p[1]).fold(f32::NEG_INFINITY, f32::max);
            let m = 0.25 * (x1 - x0).max(1.0);
            layout.mouth = Rect {
                x0: x0 - m,
                x1: x1 + m,
                y0: y0 - m,
                y1: y1 + 2.0 * m,
            };
        }
        if let Some(y) = points
            .iter()
            .filter(|(n, _)| n.starts_with("9."))
            .map(|(_, p)| p[1])
            .reduce(f32::max)
        {
            layout.nose_base_y = y;
        }
        layout
    }
}

/// The bounding box of the pixels that differ from `background`, or the whole image when none do.
pub fn foreground_bbox(img: &RgbaImage, background: [u8; 3]) -> Rect {
    let (w, h) = img.dimensions();
    let (mut x0, mut y0, mut x1, mut y1) = (u32::MAX, u32::MAX, 0, 0);
    for (x, y, p) in img.enumerate_pixels() {
        let d = (0..3)
            .map(|c| (p[c] as i32 - background[c] as i32).abs())
            .max()
            .unwrap_or(0);
        if d > 8 {
            x0 = x0.min(x);
            y0 = y0.min(y);
            x1 = x1.max(x + 1);
            y1 = y1.max(y + 1);
        }
    }
    if x0 == u32::MAX {
        return Rect {
            x0: 0.0,
            y0: 0.0,
            x1: w as f32,
            y1: h as f32,
        };
    }
    Rect {
        x0: x0 as f32,
        y0: y0 as f32,
        x1: x1 as f32,
        y1: y1 as f32,
    }
}

/// Mean colour of the pixels that differ from `background` (the background itself when none do).
pub fn foreground_mean(img: &RgbaImage, background: [u8; 3]) -> [u8; 3] {
    let mut sum = [0u64; 3];
    let mut n = 0u64;
    for p in img.pixels() {
        let d = (0..3)
            .map(|c| (p[c] as i32 - background[c] as i32).abs())
            .max()
            .unwrap_or(0);
        if d > 8 {
            for c in 0..3 {
                sum[c] += p[c] as u64;
            }
            n += 1;
        }
    }
    if n == 0 {
        return background;
    }
    sum.map(|s| ((s + n / 2) / n) as u8)
}

/// Hides the masked region: the mouth under a patch of the face's colour, a half face under the
/// background colour.
pub fn apply_mask(img: &mut RgbaImage, mask: Mask, layout: &FaceLayout, background: [u8; 3]) {
    let (w, h) = img.dimensions();
    let fill = if mask == Mask::Mouth {
        layout.skin
    } else {
        background
    };
    let px = [fill[0], fill[1], fill[2], 255];
    let clamp_x = |v: f32| v.round().clamp(0.0, w as f32) as u32;
    let clamp_y = |v: f32| v.round().clamp(0.0, h as f32) as u32;
    match mask {
        Mask::None => {}
        Mask::Mouth => {
            let m = layout.mouth;
            let (cx, cy) = ((m.x0 + m.x1) / 2.0, (m.y0 + m.y1) / 2.0);
            let (rx, ry) = ((m.width() / 2.0).max(0.5), (m.height() / 2.0).max(0.5));
            for y in clamp_y(m.y0)..clamp_y(m.y1) {
                for x in clamp_x(m.x0)..clamp_x(m.x1) {
                    let dx = (x as f32 + 0.5 - cx) / rx;
                    let dy = (y as f32 + 0.5 - cy) / ry;
                    if dx * dx + dy * dy <= 1.0 {
                        img.put_pixel(x, y, image::Rgba(px));
                    }
                }
            }
        }
        Mask::LowerFace | Mask::UpperFace => {
            // Full image width, so that no part of the hidden half shows beside the head.
            let (ya, yb) = if mask == Mask::LowerFace {
                (clamp_y(layout.nose_base_y), h)
            } else {
                (0, clamp_y(layout.nose_base_y))
            };
            for y in ya..yb {
                for x in 0..w {
                    img.put_pixel(x, y, image::Rgba(px));
                }
            }
        }
    }
}

/// A separable Gaussian blur of standard deviation `sigma` pixels (kernel radius ⌈3σ⌉, edges
/// clamped), on all four channels, with fixed-order f32 sums so that it is the same every run.
pub fn blur(img: &mut RgbaImage, sigma: f32) {
    if sigma <= 0.0 {
        return;
    }
    let r = (3.0 * sigma).ceil() as i64;
    let mut k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f32 = k.iter().sum();
    k.iter_mut().for_each(|v| *v /= s);
    let (w, h) = (img.width() as i64, img.height() as i64);
    let src: Vec<f32> = img.as_raw().iter().map(|&v| v as f32).collect();
    let mut tmp = vec![0.0f32; src.len()];
    for y in 0..h {
        for x in 0..w {
            for c in 0..4 {
                let mut acc = 0.0;
                for (j, kv) in k.iter().enumerate() {
                    let xx = (x + j as i64 - r).clamp(0, w - 1);
                    acc += kv * src[((y * w + xx) * 4 + c) as usize];
                }
                tmp[((y * w + x) * 4 + c) as usize] = acc;
            }
        }
    }
    let out: &mut [u8] = img;
    for y in 0..h {
        for x in 0..w {
            for c in 0..4 {
                let mut acc = 0.0;
                for (j, kv) in k.iter().enumerate() {
                    let yy = (y + j as i64 - r).clamp(0, h - 1);
                    acc += kv * tmp[((yy * w + x) * 4 + c) as usize];
                }
                out[((y * w + x) * 4 + c) as usize] = acc.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn face_image() -> RgbaImage {
        // A 40×60 "face" in a 64×80 image on black.
        let mut img = RgbaImage::from_pixel(64, 80, image::Rgba([0, 0, 0, 255]));
        for y in 10..70 {
            for x in 12..52 {
                img.put_pixel(x, y, image::Rgba([200, 150, 120, 255]));
            }
        }
        img
    }

    #[test]
    fn bbox_finds_the_face() {
        let r = foreground_bbox(&face_image(), [0, 0, 0]);
        assert_eq!((r.x0, r.y0, r.x1, r.y1), (12.0, 10.0, 52.0, 70.0));
        let empty = RgbaImage::from_pixel(8, 8, image::Rgba([0, 0, 0, 255]));
        assert_eq!(foreground_bbox(&empty, [0, 0, 0]).x1, 8.0);
    }

    #[test]
    fn masks_cover_their_region_only() {
        let img = face_image();
        assert_eq!(foreground_mean(&img, [0, 0, 0]), [200, 150, 120]);
        let layout = FaceLayout::from_bbox(foreground_bbox(&img, [0, 0, 0]), [1, 2, 3]);
        let fill = [0, 255, 0];
        let green = |i: &RgbaImage, x, y| i.get_pixel(x, y).0 == [0, 255, 0, 255];
        let mut m = img.clone();
        apply_mask(&mut m, Mask::Mouth, &layout, fill);
        let skin = |x, y| m.get_pixel(x, y).0 == [1, 2, 3, 255];
        assert!(skin(32, 54)); // centre of the mouth box (0.73 of the height)
        assert!(!skin(32, 30) && !skin(13, 54));
        let mut lo = img.clone();
        apply_mask(&mut lo, Mask::LowerFace, &layout, fill);
        assert!(green(&lo, 32, 60) && green(&lo, 2, 79) && !green(&lo, 32, 38));
        let mut up = img.clone();
        apply_mask(&mut up, Mask::UpperFace, &layout, fill);
        assert!(green(&up, 32, 20) && !green(&up, 32, 60));
        let mut none = img.clone();
        apply_mask(&mut none, Mask::None, &layout, fill);
        assert_eq!(none, img);
    }

    #[test]
    fn points_place_the_mouth() {
        let face = Rect {
            x0: 0.0,
            y0: 0.0,
            x1: 100.0,
            y1: 100.0,
        };
        let pts = vec![
            ("8.3".to_string(), [40.0, 50.0]),
            ("8.4".to_string(), [60.0, 50.0]),
            ("9.1".to_string(), [50.0, 35.0]),
        ];
        let l = FaceLayout::from_points(face, [0; 3], &pts);
        assert_eq!(
            l.mouth,
            Rect {
                x0: 35.0,
                x1: 65.0,
                y0: 45.0,
                y1: 60.0
            }
        );
        assert_eq!(l.nose_base_y, 35.0);
    }

    #[test]
    fn blur_spreads_an_impulse_as_a_gaussian_and_keeps_flat_areas() {
        let mut img = RgbaImage::from_pixel(21, 21, image::Rgba([0, 0, 0, 255]));
        img.put_pixel(10, 10, image::Rgba([255, 255, 255, 255]));
        blur(&mut img, 1.0);
        let c = img.get_pixel(10, 10)[0] as f32;
        let n = img.get_pixel(11, 10)[0] as f32;
        // 2D Gaussian, σ = 1: centre 255/(2π) ≈ 40.6, neighbour × e^{-1/2}.
        assert!((c - 40.6).abs() <= 1.0, "{c}");
        assert!((n / c - 0.6065).abs() < 0.05, "{n}");
        assert_eq!(img.get_pixel(10, 10)[3], 255);
        assert_eq!(img.get_pixel(0, 0)[0], 0);
    }
}
