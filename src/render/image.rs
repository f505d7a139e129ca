//! Linear RGB images and their PNG (sRGB, 8 bit) and EXR (linear float32) encodings.

use std::path::Path;

use crate::rgb::Rgb;

/// A linear-radiance image, row-major from the top-left corner.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height` pixels, row-major, top row first.
    pub pixels: Vec<Rgb>,
}

/// Why an image could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    /// The output file name does not end in `.png` or `.exr`.
    #[error("output {0}: the name must end in .png or .exr")]
    UnknownFormat(String),
    /// Encoding or writing failed.
    #[error("cannot write {path}: {reason}")]
    Write {
        /// The path as given.
        path: String,
        /// Why.
        reason: String,
    },
}

/// The sRGB transfer function of a linear value in [0, 1].
pub fn srgb_encode(v: f32) -> f32 {
    let v = if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 };
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

impl Image {
    /// A black image.
    pub fn new(width: u32, height: u32) -> Image {
        Image { width, height, pixels: vec![Rgb::BLACK; width as usize * height as usize] }
    }

    /// The pixel at column `x`, row `y`.
    pub fn get(&self, x: u32, y: u32) -> Rgb {
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// Means of `side` x `side` pixel blocks (whole blocks only), each pixel clamped to 1 like
    /// [`relative_rmse`]: what remains of an image when single pixels (edge coverage, sampling
    /// noise) are averaged out, to compare images at a coarser scale.
    pub fn block_means(&self, side: u32) -> Image {
        let side = side.max(1);
        let (w, h) = (self.width / side, self.height / side);
        let mut out = Image::new(w, h);
        let norm = 1.0 / (side * side) as f32;
        for y in 0..h {
            for x in 0..w {
                let mut acc = Rgb::BLACK;
                for dy in 0..side {
                    for dx in 0..side {
                        acc += self.get(side * x + dx, side * y + dy).min_scalar(1.0);
                    }
                }
                out.pixels[(y * w + x) as usize] = acc * norm;
            }
        }
        out
    }

    /// The pixels of columns `x0..x1` and rows `y0..y1`, cut to the image.
    pub fn crop(&self, (x0, y0): (u32, u32), (x1, y1): (u32, u32)) -> Image {
        let (x1, y1) = (x1.min(self.width), y1.min(self.height));
        let (x0, y0) = (x0.min(x1), y0.min(y1));
        let pixels =
            (y0..y1).flat_map(|y| (x0..x1).map(move |x| (x, y))).map(|(x, y)| self.get(x, y)).collect();
        Image { width: x1 - x0, height: y1 - y0, pixels }
    }

    /// Mean luminance over all pixels.
    pub fn mean_luminance(&self) -> f32 {
        if self.pixels.is_empty() {
            return 0.0;
        }
        (self.pixels.iter().map(|p| p.luminance() as f64).sum::<f64>() / self.pixels.len() as f64) as f32
    }

    /// 8-bit sRGB RGB bytes (clamped to [0, 1] radiance).
    pub fn to_srgb8(&self) -> Vec<u8> {
        self.pixels.iter().flat_map(|p| p.to_array().map(|c| (srgb_encode(c) * 255.0 + 0.5) as u8)).collect()
    }

    /// PNG bytes (sRGB, 8 bit).
    pub fn png_bytes(&self) -> Result<Vec<u8>, ImageError> {
        let mut out = std::io::Cursor::new(Vec::new());
        image::RgbImage::from_raw(self.width, self.height, self.to_srgb8())
            .ok_or_else(|| ImageError::Write { path: "png".into(), reason: "size mismatch".into() })?
            .write_to(&mut out, image::ImageFormat::Png)
            .map_err(|e| ImageError::Write { path: "png".into(), reason: e.to_string() })?;
        Ok(out.into_inner())
    }

    /// OpenEXR bytes (linear RGB, float32).
    pub fn exr_bytes(&self) -> Result<Vec<u8>, ImageError> {
        let data: Vec<f32> = self.pixels.iter().flat_map(|p| p.to_array()).collect();
        let mut out = std::io::Cursor::new(Vec::new());
        image::Rgb32FImage::from_raw(self.width, self.height, data)
            .ok_or_else(|| ImageError::Write { path: "exr".into(), reason: "size mismatch".into() })?
            .write_to(&mut out, image::ImageFormat::OpenExr)
            .map_err(|e| ImageError::Write { path: "exr".into(), reason: e.to_string() })?;
        Ok(out.into_inner())
    }

    /// Write to `path`, choosing PNG or EXR by its extension.
    pub fn save(&self, path: &Path) -> Result<(), ImageError> {
        self.save_exposed(path, 0.0)
    }

    /// The image scaled by `2^stops`.
    pub fn exposed(&self, stops: f32) -> Image {
        let k = stops.exp2();
        Image { width: self.width, height: self.height, pixels: self.pixels.iter().map(|&p| p * k).collect() }
    }

    /// As [`Image::save`], a PNG exposed by `stops` (`2^stops` times the radiance before the
    /// clamp); an EXR stays linear.
    pub fn save_exposed(&self, path: &Path, stops: f32) -> Result<(), ImageError> {
        let name = path.display().to_string();
        let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
        let bytes = match ext.as_deref() {
            Some("png") if stops != 0.0 => self.exposed(stops).png_bytes()?,
            Some("png") => self.png_bytes()?,
            Some("exr") => self.exr_bytes()?,
            _ => return Err(ImageError::UnknownFormat(name)),
        };
        std::fs::write(path, bytes).map_err(|e| ImageError::Write { path: name, reason: e.to_string() })
    }

    /// Read a linear EXR back (used by tests and the benchmarks).
    pub fn load_exr(path: &Path) -> Result<Image, ImageError> {
        let err = |e: String| ImageError::Write { path: path.display().to_string(), reason: e };
        let img = image::open(path).map_err(|e| err(e.to_string()))?.into_rgb32f();
        let (width, height) = img.dimensions();
        let pixels = img.pixels().map(|p| Rgb::new(p[0], p[1], p[2])).collect();
        Ok(Image { width, height, pixels })
    }
}

/// Relative RMSE of `image` against `reference`: RMSE over the reference's mean, both clamped to
/// radiance 1 (the measure the project's accuracy targets use). Channels are averaged.
pub fn relative_rmse(image: &Image, reference: &Image) -> f32 {
    assert_eq!((image.width, image.height), (reference.width, reference.height));
    let mut se = 0.0f64;
    let mut mean = 0.0f64;
    for (a, b) in image.pixels.iter().zip(&reference.pixels) {
        let (a, b) = (a.min_scalar(1.0), b.min_scalar(1.0));
        let d = a - b;
        se += ((d.r * d.r + d.g * d.g + d.b * d.b) / 3.0) as f64;
        mean += b.mean() as f64;
    }
    let n = image.pixels.len().max(1) as f64;
    ((se / n).sqrt() / (mean / n).max(1e-30)) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_means_clamp_and_average_whole_blocks_and_crop_cuts_to_the_image() {
        // 5x2: columns 0..4 make two 2x2 blocks, column 4 is left over.
        let mut img = Image::new(5, 2);
        for (i, p) in img.pixels.iter_mut().enumerate() {
            *p = Rgb::splat(i as f32 * 0.1);
        }
        img.pixels[0] = Rgb::splat(9.0); // clamped to 1 first
        let b = img.block_means(2);
        assert_eq!((b.width, b.height), (2, 1));
        // Block 0: pixels 0, 1, 5, 6 = 1, 0.1, 0.5, 0.6; block 1: 2, 3, 7, 8.
        assert!((b.pixels[0].r - (1.0 + 0.1 + 0.5 + 0.6) / 4.0).abs() < 1e-6);
        assert!((b.pixels[1].r - (0.2 + 0.3 + 0.7 + 0.8) / 4.0).abs() < 1e-6);
        let c = img.crop((3, 1), (9, 9));
        assert_eq!((c.width, c.height), (2, 1));
        assert_eq!(c.pixels, vec![img.get(3, 1), img.get(4, 1)]);
        assert!(img.crop((7, 0), (9, 2)).pixels.is_empty());
    }
}
