//! The figures' PNG files: an RGB drawing written as an indexed (palette)
//! PNG, at most 256 colours, 8 bits a pixel instead of 24.
//!
//! A figure is a few line colours, the segment shades and anti-aliased text
//! on white: a few hundred colours in all, most of them edge pixels of the
//! text. [`Palette::of`] keeps the 256 most frequent colours (exact when
//! the drawing has no more) and gives every other colour its nearest
//! palette entry (squared RGB distance), so a line, a shade or a letter
//! keeps its own colour and only rare edge pixels move to a neighbour;
//! [`write_indexed`] writes the PNG (zlib's default level, no row filter —
//! filters do not help palette images). The figures of a 32 s run are
//! about 4× smaller than as RGB (docs/view.md, *Measured*).

use std::collections::HashMap;
use std::path::Path;

/// Why a PNG could not be written.
#[derive(Debug, thiserror::Error)]
pub enum PngError {
    #[error("the image is {got} bytes, not {w}×{h} RGB pixels")]
    Size { w: u32, h: u32, got: usize },
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("PNG encoding: {0}")]
    Encode(#[from] png::EncodingError),
}

/// Most colours of an indexed PNG.
pub const MAX_COLOURS: usize = 256;

/// A palette and the index of every pixel in it.
#[derive(Debug)]
pub struct Palette {
    /// RGB triples, `colours.len() ≤ MAX_COLOURS`.
    pub colours: Vec<[u8; 3]>,
    /// One index per pixel, row-major.
    pub indices: Vec<u8>,
    /// Pixels whose colour was not in the palette (moved to the nearest).
    pub approximated: usize,
}

impl Palette {
    /// The palette of an RGB image (`rgb.len()` a multiple of 3).
    pub fn of(rgb: &[u8]) -> Palette {
        // A figure is mostly long runs of one colour (the white around the
        // data, a shade, a line): count runs, one hash lookup per run.
        let mut count: HashMap<[u8; 3], usize> = HashMap::new();
        let mut run: Option<([u8; 3], usize)> = None;
        for p in rgb.chunks_exact(3) {
            let c = [p[0], p[1], p[2]];
            match &mut run {
                Some((rc, n)) if *rc == c => *n += 1,
                _ => {
                    if let Some((rc, n)) = run.replace((c, 1)) {
                        *count.entry(rc).or_default() += n;
                    }
                }
            }
        }
        if let Some((rc, n)) = run {
            *count.entry(rc).or_default() += n;
        }
        let mut by_count: Vec<([u8; 3], usize)> = count.into_iter().collect();
        // most frequent first; ties by colour, so the file is reproducible
        by_count.sort_unstable_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let colours: Vec<[u8; 3]> = by_count.iter().take(MAX_COLOURS).map(|(c, _)| *c).collect();
        let mut index: HashMap<[u8; 3], u8> = colours
            .iter()
            .enumerate()
            .map(|(i, c)| (*c, i as u8))
            .collect();
        let nearest = |c: [u8; 3]| -> u8 {
            let d = |p: &[u8; 3]| -> i32 {
                (0..3)
                    .map(|k| (p[k] as i32 - c[k] as i32).pow(2))
                    .sum::<i32>()
            };
            (0..colours.len())
                .min_by_key(|&i| d(&colours[i]))
                .unwrap_or(0) as u8
        };
        let mut approximated = 0;
        let mut last: Option<([u8; 3], u8)> = None;
        let indices = rgb
            .chunks_exact(3)
            .map(|p| {
                let c = [p[0], p[1], p[2]];
                let i = match last {
                    Some((lc, li)) if lc == c => li,
                    _ => *index.entry(c).or_insert_with(|| nearest(c)),
                };
                last = Some((c, i));
                if colours[i as usize] != c {
                    approximated += 1;
                }
                i
            })
            .collect();
        Palette {
            colours,
            indices,
            approximated,
        }
    }
}

/// Write the RGB image `rgb` (`w × h`, row-major) as an indexed PNG.
pub fn write_indexed(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<Palette, PngError> {
    if rgb.len() != w as usize * h as usize * 3 {
        return Err(PngError::Size {
            w,
            h,
            got: rgb.len(),
        });
    }
    let pal = Palette::of(rgb);
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut enc = png::Encoder::new(file, w, h);
    enc.set_color(png::ColorType::Indexed);
    enc.set_depth(png::BitDepth::Eight);
    enc.set_palette(pal.colours.iter().flatten().copied().collect::<Vec<u8>>());
    enc.set_compression(png::Compression::Default);
    enc.set_filter(png::FilterType::NoFilter);
    let mut writer = enc.write_header()?;
    writer.write_image_data(&pal.indices)?;
    writer.finish()?;
    Ok(pal)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn few_colours_are_kept_exactly_and_many_go_to_the_nearest() {
        // 300 colours: 3 frequent, 297 once each, near grey 100
        let mut rgb = Vec::new();
        for _ in 0..1000 {
            rgb.extend([255, 255, 255, 0, 0, 0, 100, 100, 100]);
        }
        for k in 0..297u32 {
            rgb.extend([100 + (k % 3) as u8, 100 + (k / 3 % 3) as u8, (k / 9) as u8]);
        }
        let pal = Palette::of(&rgb);
        assert_eq!(pal.colours.len(), MAX_COLOURS);
        assert_eq!(
            &pal.colours[..3],
            &[[0, 0, 0], [100, 100, 100], [255, 255, 255]]
        );
        assert_eq!(pal.approximated, 300 - MAX_COLOURS);
        for (p, &i) in rgb.chunks_exact(3).zip(&pal.indices) {
            let c = pal.colours[i as usize];
            let d: i32 = (0..3).map(|k| (p[k] as i32 - c[k] as i32).pow(2)).sum();
            assert!(d <= 3, "{p:?} drawn as {c:?}");
        }
        // an image of few colours is exact
        let small = Palette::of(&rgb[..9000]);
        assert_eq!((small.colours.len(), small.approximated), (3, 0));
    }

    #[test]
    fn an_indexed_png_reads_back_as_the_image() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.png");
        let (w, h) = (40u32, 30u32);
        let rgb: Vec<u8> = (0..w * h)
            .flat_map(|i| [(i % 7 * 30) as u8, (i % 5 * 50) as u8, 200])
            .collect();
        write_indexed(&p, w, h, &rgb).unwrap();
        let mut dec = png::Decoder::new(std::fs::File::open(&p).unwrap());
        dec.set_transformations(png::Transformations::EXPAND);
        let mut reader = dec.read_info().unwrap();
        assert_eq!(reader.info().color_type, png::ColorType::Indexed);
        let mut buf = vec![0; reader.output_buffer_size()];
        reader.next_frame(&mut buf).unwrap();
        assert_eq!(buf, rgb);
        let e = write_indexed(&p, w, h + 1, &rgb).unwrap_err();
        assert!(e.to_string().contains("not 40×31 RGB pixels"), "{e}");
    }
}
