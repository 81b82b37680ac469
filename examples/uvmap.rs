//! Draws a part's UV layout (triangle edges) over black, to see where the islands lie.
//! cargo run --example uvmap -- assets/generic/head.glb skin uv.png
fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let set = talkinghead::model::read_glb(std::path::Path::new(&a[0]))?;
    let part = set.part(&a[1]).ok_or("no such part")?;
    let n = 1024u32;
    let mut img = image::RgbImage::new(n, n);
    for t in part.indices.chunks_exact(3) {
        for k in 0..3 {
            let (p, q) = (part.uvs[t[k] as usize], part.uvs[t[(k + 1) % 3] as usize]);
            for s in 0..=32 {
                let f = s as f32 / 32.0;
                let (u, v) = (p[0] + (q[0] - p[0]) * f, p[1] + (q[1] - p[1]) * f);
                let (x, y) = ((u * n as f32) as i64, (v * n as f32) as i64);
                if x >= 0 && y >= 0 && x < n as i64 && y < n as i64 {
                    img.put_pixel(x as u32, y as u32, image::Rgb([255, 255, 255]));
                }
            }
        }
    }
    img.save(&a[2])?;
    Ok(())
}
