//! `trirad compare`: an image against a reference.

use std::path::Path;

use trirad::Rgb;

pub fn parse_region(s: &str) -> Result<[u32; 4], String> {
    let v: Vec<u32> =
        s.split(',').map(|p| p.trim().parse::<u32>()).collect::<Result<_, _>>().map_err(|e| e.to_string())?;
    match v[..] {
        [x0, y0, x1, y1] if x0 < x1 && y0 < y1 => Ok([x0, y0, x1, y1]),
        _ => Err(format!("expected X0,Y0,X1,Y1 with X0 < X1 and Y0 < Y1, got {s:?}")),
    }
}

pub fn compare(
    image: &Path,
    reference: &Path,
    diff: Option<&Path>,
    block: Option<u32>,
    region: Option<[u32; 4]>,
) -> Result<(), String> {
    use trirad::render::relative_rmse;
    let a = trirad::render::Image::load_exr(image).map_err(|e| e.to_string())?;
    let b = trirad::render::Image::load_exr(reference).map_err(|e| e.to_string())?;
    if (a.width, a.height) != (b.width, b.height) {
        return Err(format!("sizes differ: {}x{} and {}x{}", a.width, a.height, b.width, b.height));
    }
    let ratio = |a: &trirad::render::Image, b: &trirad::render::Image| {
        a.mean_luminance() / b.mean_luminance().max(f32::MIN_POSITIVE)
    };
    let mut out = format!("{{\"rel_rmse\": {}, \"mean_ratio\": {}", relative_rmse(&a, &b), ratio(&a, &b));
    if let Some(n) = block {
        let (ba, bb) = (a.block_means(n), b.block_means(n));
        if ba.pixels.is_empty() {
            return Err(format!("--block {n} is larger than the {}x{} image", a.width, a.height));
        }
        out += &format!(", \"block_rel_rmse\": {}", relative_rmse(&ba, &bb));
    }
    if let Some([x0, y0, x1, y1]) = region {
        let (ra, rb) = (a.crop((x0, y0), (x1, y1)), b.crop((x0, y0), (x1, y1)));
        if ra.pixels.is_empty() {
            return Err(format!(
                "--region {x0},{y0},{x1},{y1} is outside the {}x{} image",
                a.width, a.height
            ));
        }
        out += &format!(", \"region_ratio\": {}", ratio(&ra, &rb));
    }
    println!("{out}}}");
    if let Some(path) = diff {
        let scale = 2.0 / b.mean_luminance().max(f32::MIN_POSITIVE);
        let pixels = a
            .pixels
            .iter()
            .zip(&b.pixels)
            .map(|(p, q)| {
                let d = (p.min_scalar(1.0).mean() - q.min_scalar(1.0).mean()) * scale;
                if d > 0.0 {
                    Rgb::new(d, 0.0, 0.0)
                } else {
                    Rgb::new(0.0, 0.0, -d)
                }
            })
            .collect();
        let img = trirad::render::Image { width: a.width, height: a.height, pixels };
        img.save(path).map_err(|e| e.to_string())?;
    }
    Ok(())
}
