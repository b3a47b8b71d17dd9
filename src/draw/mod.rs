//! Raster drawing for prompt images: thick lines, boxes, dots, mask tints and outlined text.

pub mod font;

use image::{Rgb, RgbImage};

pub const GREEN: Rgb<u8> = Rgb([40, 220, 60]);
pub const BLUE: Rgb<u8> = Rgb([40, 110, 255]);
pub const RED: Rgb<u8> = Rgb([235, 50, 40]);
pub const YELLOW: Rgb<u8> = Rgb([250, 210, 40]);
pub const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
pub const BLACK: Rgb<u8> = Rgb([0, 0, 0]);

/// Text scale so that 7-pixel glyphs are at least `min_px` tall once the image is shown
/// `shown_width` pixels wide.
pub fn text_scale(image_width: u32, shown_width: u32, min_px: u32) -> u32 {
    let factor = image_width as f64 / shown_width.max(1) as f64;
    ((min_px as f64 * factor) / 7.0).ceil().max(1.0) as u32
}

#[inline]
fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

#[inline]
fn blend(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>, alpha: f32) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        let p = img.get_pixel_mut(x as u32, y as u32);
        for i in 0..3 {
            p.0[i] = (p.0[i] as f32 * (1.0 - alpha) + c.0[i] as f32 * alpha).round() as u8;
        }
    }
}

/// A filled disc.
pub fn dot(img: &mut RgbImage, cx: f64, cy: f64, r: f64, c: Rgb<u8>) {
    let ri = r.ceil() as i64;
    let (x0, y0) = (cx.round() as i64, cy.round() as i64);
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if ((dx * dx + dy * dy) as f64) <= r * r {
                put(img, x0 + dx, y0 + dy, c);
            }
        }
    }
}

/// A line of the given width (square brush).
pub fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), width: f64, c: Rgb<u8>) {
    let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    let steps = (len * 2.0).ceil().max(1.0) as usize;
    let r = (width / 2.0).max(0.5);
    for i in 0..=steps {
        let t = i as f64 / steps as f64;
        let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
        dot(img, x, y, r, c);
    }
}

/// A rectangle outline.
pub fn rect(img: &mut RgbImage, x0: f64, y0: f64, x1: f64, y1: f64, width: f64, c: Rgb<u8>) {
    line(img, (x0, y0), (x1, y0), width, c);
    line(img, (x1, y0), (x1, y1), width, c);
    line(img, (x1, y1), (x0, y1), width, c);
    line(img, (x0, y1), (x0, y0), width, c);
}

/// A filled, translucent rectangle.
pub fn fill_rect(img: &mut RgbImage, x0: i64, y0: i64, x1: i64, y1: i64, c: Rgb<u8>, alpha: f32) {
    for y in y0.max(0)..y1.min(img.height() as i64) {
        for x in x0.max(0)..x1.min(img.width() as i64) {
            blend(img, x, y, c, alpha);
        }
    }
}

/// Tints the pixels where `mask` is set (mask has the image's size, row-major).
pub fn tint_mask(img: &mut RgbImage, mask: &[bool], c: Rgb<u8>, alpha: f32) {
    let w = img.width() as usize;
    for (i, m) in mask.iter().enumerate() {
        if *m {
            blend(img, (i % w) as i64, (i / w) as i64, c, alpha);
        }
    }
}

/// Size in pixels of `text` at `scale`.
pub fn text_size(text: &str, scale: u32) -> (u32, u32) {
    let n = text.chars().count() as u32;
    (n * 6 * scale, 7 * scale)
}

/// Draws text with its top-left at (x, y) on a dark translucent plate, so that it stays
/// legible on any background.
pub fn label(img: &mut RgbImage, x: i64, y: i64, text: &str, scale: u32, c: Rgb<u8>) {
    let (w, h) = text_size(text, scale);
    let pad = scale as i64 * 2;
    // Keep the label inside the image.
    let x = x.clamp(0, (img.width() as i64 - w as i64 - 2 * pad).max(0));
    let y = y.clamp(0, (img.height() as i64 - h as i64 - 2 * pad).max(0));
    fill_rect(
        img,
        x,
        y,
        x + w as i64 + 2 * pad,
        y + h as i64 + 2 * pad,
        BLACK,
        0.6,
    );
    text_at(img, x + pad, y + pad, text, scale, c);
}

/// Draws text without a plate.
pub fn text_at(img: &mut RgbImage, x: i64, y: i64, text: &str, scale: u32, c: Rgb<u8>) {
    let s = scale as i64;
    for (i, ch) in text.chars().enumerate() {
        let g = font::glyph(ch);
        let ox = x + i as i64 * 6 * s;
        for (row, bits) in g.iter().enumerate() {
            for col in 0..5 {
                if bits & (1 << (4 - col)) != 0 {
                    for dy in 0..s {
                        for dx in 0..s {
                            put(img, ox + col * s + dx, y + row as i64 * s + dy, c);
                        }
                    }
                }
            }
        }
    }
}

/// Resizes so that the longest side is at most `max_side` (never enlarges).
pub fn fit_within(img: &RgbImage, max_side: u32) -> RgbImage {
    let (w, h) = img.dimensions();
    let longest = w.max(h);
    if longest <= max_side {
        return img.clone();
    }
    let s = max_side as f64 / longest as f64;
    let (nw, nh) = (
        ((w as f64) * s).round().max(1.0) as u32,
        ((h as f64) * s).round().max(1.0) as u32,
    );
    downscale_area(img, nw, nh)
}

/// Fixed-point weights of one axis of an area-average resample: for each output sample, the
/// first source sample and the share of each of the next `taps` samples it covers (summing to
/// `1 << 14`; zero-padded, and always inside the source).
struct AreaWeights {
    first: Vec<usize>,
    taps: usize,
    weights: Vec<u32>,
}

fn area_weights(src: u32, dst: u32) -> AreaWeights {
    const ONE: u32 = 1 << 14;
    let scale = src as f64 / dst as f64;
    let taps = (scale.ceil() as usize + 1).min(src as usize);
    let mut first = Vec::with_capacity(dst as usize);
    let mut weights = vec![0u32; dst as usize * taps];
    for i in 0..dst as usize {
        let (lo, hi) = (i as f64 * scale, ((i + 1) as f64 * scale).min(src as f64));
        // Start early enough that all taps stay inside the source.
        let start = (lo.floor() as usize).min(src as usize - taps);
        let w = &mut weights[i * taps..(i + 1) * taps];
        for (k, wk) in w.iter_mut().enumerate() {
            let j = (start + k) as f64;
            let cover = hi.min(j + 1.0) - lo.max(j);
            *wk = (cover.max(0.0) / (hi - lo) * ONE as f64).round() as u32;
        }
        // Exactly ONE in total, so that a flat image stays flat.
        let sum: u32 = w.iter().sum();
        if let Some(k) = (0..taps).max_by_key(|&k| w[k]) {
            w[k] = (w[k] + ONE).saturating_sub(sum);
        }
        first.push(start);
    }
    AreaWeights {
        first,
        taps,
        weights,
    }
}

/// Downscales by averaging the source area under each output pixel (a box filter with exact
/// fractional coverage), in integer arithmetic: the anti-aliased shrink a prompt image needs,
/// several times faster than a general resampling filter. Never enlarges: a larger target is
/// clamped to the source size.
pub fn downscale_area(img: &RgbImage, width: u32, height: u32) -> RgbImage {
    let (sw, sh) = img.dimensions();
    let (w, h) = (width.clamp(1, sw.max(1)), height.clamp(1, sh.max(1)));
    if (w, h) == (sw, sh) || sw == 0 || sh == 0 {
        return img.clone();
    }
    let (xs, ys) = (area_weights(sw, w), area_weights(sh, h));
    let src = img.as_raw();
    let (sstride, stride) = (sw as usize * 3, w as usize * 3);
    // Horizontal pass into 16-bit samples (8 bits of headroom), then vertical.
    let mut mid = vec![0u16; stride * sh as usize];
    for (row, out) in src.chunks_exact(sstride).zip(mid.chunks_exact_mut(stride)) {
        for ((px, &start), wts) in out
            .chunks_exact_mut(3)
            .zip(&xs.first)
            .zip(xs.weights.chunks_exact(xs.taps))
        {
            let taps = &row[start * 3..(start + xs.taps) * 3];
            let mut acc = [32u32; 3];
            // Sums stay below 255 << 16: no overflow, so plain wrapping arithmetic (which
            // vectorizes; this crate keeps overflow checks on in release builds).
            for (p, &wt) in taps.chunks_exact(3).zip(wts) {
                acc[0] = acc[0].wrapping_add(wt.wrapping_mul(p[0] as u32));
                acc[1] = acc[1].wrapping_add(wt.wrapping_mul(p[1] as u32));
                acc[2] = acc[2].wrapping_add(wt.wrapping_mul(p[2] as u32));
            }
            px[0] = (acc[0] >> 6) as u16;
            px[1] = (acc[1] >> 6) as u16;
            px[2] = (acc[2] >> 6) as u16;
        }
    }
    let mut out = vec![0u8; stride * h as usize];
    let mut acc = vec![0u32; stride];
    for ((orow, &start), wts) in out
        .chunks_exact_mut(stride)
        .zip(&ys.first)
        .zip(ys.weights.chunks_exact(ys.taps))
    {
        acc.fill(1 << 21);
        for (k, &wt) in wts.iter().enumerate() {
            if wt == 0 {
                continue;
            }
            let row = &mid[(start + k) * stride..(start + k + 1) * stride];
            // At most 65280 << 14 in total: below u32::MAX.
            for (a, &v) in acc.iter_mut().zip(row) {
                *a = a.wrapping_add(wt.wrapping_mul(v as u32));
            }
        }
        for (o, a) in orow.iter_mut().zip(&acc) {
            *o = (a >> 22).min(255) as u8;
        }
    }
    RgbImage::from_raw(w, h, out).expect("sized buffer")
}

/// JPEG bytes of an image.
pub fn encode_jpeg(img: &RgbImage, quality: u8) -> Result<Vec<u8>, image::ImageError> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality).encode_image(img)?;
    Ok(out)
}

/// PNG bytes of an image.
pub fn encode_png(img: &RgbImage) -> Result<Vec<u8>, image::ImageError> {
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Adaptive,
    )
    .write_image(
        img.as_raw(),
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(out)
}

use image::ImageEncoder as _;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_drawn_inside_the_image() {
        let mut img = RgbImage::new(100, 40);
        label(&mut img, 90, 30, "8.1 cm", 2, GREEN);
        let ink = img.pixels().filter(|p| p.0 == GREEN.0).count();
        assert!(ink > 50);
    }

    #[test]
    fn area_downscale_averages_exactly() {
        // A flat image stays flat at any ratio.
        let flat = RgbImage::from_pixel(1920, 1440, Rgb([200, 17, 255]));
        let small = downscale_area(&flat, 1024, 768);
        assert_eq!(small.dimensions(), (1024, 768));
        assert!(small.pixels().all(|p| p.0 == [200, 17, 255]));
        // 2x2 blocks average to their mean; a 1-px checkerboard goes grey, not aliased.
        let checker = RgbImage::from_fn(8, 6, |x, y| {
            if (x + y) % 2 == 0 {
                Rgb([0, 0, 0])
            } else {
                Rgb([255, 255, 255])
            }
        });
        let half = downscale_area(&checker, 4, 3);
        assert!(
            half.pixels()
                .all(|p| p.0.iter().all(|&c| (127..=128).contains(&c))),
            "{half:?}"
        );
        // A fractional ratio: 3 source columns [0, 90, 180] into 2 output columns split
        // the middle one: (0 + 45) / 1.5 = 30 and (45 + 180) / 1.5 = 150.
        let ramp = RgbImage::from_fn(3, 1, |x, _| Rgb([(x * 90) as u8; 3]));
        let two = downscale_area(&ramp, 2, 1);
        assert_eq!(
            [two.get_pixel(0, 0).0[0], two.get_pixel(1, 0).0[0]],
            [30, 150]
        );
        // Never enlarges.
        assert_eq!(downscale_area(&ramp, 10, 10).dimensions(), (3, 1));
    }

    #[test]
    fn scale_keeps_glyphs_legible_when_downscaled() {
        // 1920 px shown at 640: 10 px glyphs need scale 5 (35 px, 11.7 px once shown).
        assert_eq!(text_scale(1920, 640, 10), 5);
        assert_eq!(text_scale(640, 640, 10), 2);
    }
}
