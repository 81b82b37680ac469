//! Sizes and colours written as text, as options and stimulus-list cells give them. Plain
//! functions with no GPU in them (the fuzz target of the stimulus list compiles this file alone).

/// The largest image side the renderer draws (wgpu's default texture limit).
pub const MAX_SIDE: u32 = 8192;

/// An image or window size written `WIDTHxHEIGHT` (e.g. `640x480`): whole numbers from 1 to
/// [`MAX_SIDE`]. Every option and stimulus-list cell that takes a size reads it here.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let s = s.trim();
    let bad = || format!("`{s}` is not a size: expected WIDTHxHEIGHT, e.g. 640x480");
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let w: u32 = w.trim().parse().map_err(|_| bad())?;
    let h: u32 = h.trim().parse().map_err(|_| bad())?;
    if w == 0 || h == 0 {
        return Err(bad());
    }
    if w > MAX_SIDE || h > MAX_SIDE {
        return Err(format!("`{s}` is larger than {MAX_SIDE} pixels on a side"));
    }
    Ok((w, h))
}

/// A colour written `#rrggbb` (or `rrggbb`), e.g. `#303338`.
pub fn parse_color(s: &str) -> Result<[u8; 3], String> {
    let t = s.trim();
    let hex = t.strip_prefix('#').unwrap_or(t);
    let bad = || format!("`{t}` is not a colour: expected #rrggbb, e.g. #303338");
    if hex.len() != 6 || !hex.chars().all(|c| c.is_ascii_hexdigit()) {
        return Err(bad());
    }
    let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).map_err(|_| bad());
    Ok([byte(0)?, byte(2)?, byte(4)?])
}

/// The `#rrggbb` form of a colour.
pub fn format_color(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_and_reject() {
        assert_eq!(parse_size("640x480").unwrap(), (640, 480));
        assert_eq!(parse_size(" 16X9 ").unwrap(), (16, 9));
        for bad in ["640", "640x", "x480", "0x10", "-4x4", "64*64", "9000x10"] {
            assert!(parse_size(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn colours_parse() {
        assert_eq!(parse_color("#ff8000").unwrap(), [255, 128, 0]);
        assert_eq!(parse_color("303338").unwrap(), [0x30, 0x33, 0x38]);
        assert_eq!(format_color([255, 128, 0]), "#ff8000");
        assert!(parse_color("#ff80").is_err() && parse_color("red").is_err());
    }
}
