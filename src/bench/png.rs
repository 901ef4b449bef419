//! `bench png`: the PNG settings a dataset could be written with, weighed on that dataset's own
//! images: encoding time and size per output kind, each setting's files checked to decode to the
//! same samples as the files on disk.

use crate::dataset::outputs::Output;
use crate::infra::png::{encode_png_as, read_png, read_png_bytes, PngSettings};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;
use std::time::Instant;

/// The settings `bench png` weighs, the png crate's default first.
pub const CANDIDATES: [PngSettings; 7] = [
    PngSettings::ZLIB_6_ADAPTIVE,
    PngSettings::ZLIB_3_ADAPTIVE,
    PngSettings::ZLIB_1_ADAPTIVE,
    PngSettings::ZLIB_1_UP,
    PngSettings::FDEFLATE_ADAPTIVE,
    PngSettings::FDEFLATE_UP,
    PngSettings::FDEFLATE_PAETH,
];

/// One output kind encoded with one setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PngBenchRow {
    pub output: String,
    pub setting: String,
    /// Whether the dataset writes this output with this setting ([`Output::png_settings`]).
    pub chosen: bool,
    pub images: usize,
    /// Encoding time per image, ms: the fastest of the rounds (settings alternate within a round).
    pub ms_per_image: f64,
    pub kb_per_image: f64,
    /// Time and size over zlib 6's (the first candidate), same output, same run.
    pub time_vs_current: f64,
    pub size_vs_current: f64,
}

impl PngBenchRow {
    pub fn header() -> String {
        format!(
            "{:<6} {:<20} {:>6} {:>9} {:>9} {:>8} {:>8}",
            "output", "setting (* written)", "images", "ms/img", "KB/img", "time×", "size×"
        )
    }
}

impl fmt::Display for PngBenchRow {
    fn fmt(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(
            f,
            "{:<6} {:<20} {:>6} {:>9.3} {:>9.1} {:>8.2} {:>8.2}",
            self.output,
            format!("{}{}", self.setting, if self.chosen { " *" } else { "" }),
            self.images,
            self.ms_per_image,
            self.kb_per_image,
            self.time_vs_current,
            self.size_vs_current
        )
    }
}

/// An image's raw samples as its file holds them.
struct Raw {
    data: Vec<u8>,
    info: png::OutputInfo,
}

fn encode(raw: &Raw, settings: PngSettings) -> Result<Vec<u8>> {
    let i = &raw.info;
    encode_png_as(&raw.data, i.width, i.height, i.color_type, i.bit_depth, settings)
}

/// Weighs [`CANDIDATES`] on up to `limit` images of each output kind `data` holds, `rounds` times
/// (the settings in turn within a round, so a machine's swings touch all alike). Fails if a
/// setting's file does not decode to the samples of the file it re-encodes.
pub fn bench_png(data: &Path, limit: usize, rounds: usize, emit: &mut dyn FnMut(&PngBenchRow)) -> Result<()> {
    if limit == 0 || rounds == 0 {
        return Err(Error::Config("--images and --rounds must be at least 1".into()));
    }
    let mut any = false;
    for kind in Output::ALL {
        let dir = data.join(kind.dir());
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        let mut files: Vec<_> =
            entries.flatten().map(|e| e.path()).filter(|p| p.extension().is_some_and(|x| x == "png")).collect();
        files.sort();
        files.truncate(limit);
        let images: Vec<Raw> =
            files.iter().map(|p| read_png(p).map(|(data, info)| Raw { data, info })).collect::<Result<_>>()?;
        if images.is_empty() {
            continue;
        }
        any = true;
        for s in CANDIDATES {
            for (raw, path) in images.iter().zip(&files) {
                let same = read_png_bytes(&encode(raw, s)?).is_ok_and(|(back, _)| back == raw.data);
                if !same {
                    return Err(Error::format(path, format!("{} does not decode to the same samples", s.name)));
                }
            }
        }
        let mut best = vec![f64::INFINITY; CANDIDATES.len()];
        let mut bytes = vec![0usize; CANDIDATES.len()];
        for round in 0..rounds {
            for k in 0..CANDIDATES.len() {
                let j = (k + round) % CANDIDATES.len();
                let t = Instant::now();
                let mut total = 0;
                for raw in &images {
                    total += encode(raw, CANDIDATES[j])?.len();
                }
                best[j] = best[j].min(t.elapsed().as_secs_f64());
                bytes[j] = total;
            }
        }
        let n = images.len();
        for (j, s) in CANDIDATES.iter().enumerate() {
            emit(&PngBenchRow {
                output: kind.name().into(),
                setting: s.name.into(),
                chosen: kind.png_settings().name == s.name,
                images: n,
                ms_per_image: best[j] * 1e3 / n as f64,
                kb_per_image: bytes[j] as f64 / 1024.0 / n as f64,
                time_vs_current: best[j] / best[0],
                size_vs_current: bytes[j] as f64 / bytes[0] as f64,
            });
        }
    }
    if !any {
        return Err(Error::format(data, "no PNG images in images/, depth/, mask/ or uv/"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::outputs;

    /// A 24×24 sample image: a disc with a gradient on it over a flat table, as the outputs are.
    fn aux() -> Vec<[f32; 4]> {
        (0..24 * 24)
            .map(|i| {
                let (x, y) = ((i % 24) as f32 / 23.0, (i / 24) as f32 / 23.0);
                let on = (x - 0.5).powi(2) + (y - 0.5).powi(2) < 0.16;
                [0.5 + 0.01 * x, x, y, if on { 1.0 } else { 0.0 }]
            })
            .collect()
    }

    #[test]
    fn every_setting_decodes_to_the_samples_every_output_wrote() {
        let aux = aux();
        let rgb: Vec<u8> = aux.iter().flat_map(|p| [(p[1] * 255.0) as u8, (p[2] * 255.0) as u8, 40]).collect();
        for kind in Output::ALL {
            let (data, info) = read_png_bytes(&outputs::encode(kind, 24, &rgb, Some(&aux)).unwrap()).unwrap();
            let raw = Raw { data, info };
            for s in CANDIDATES {
                assert_eq!(read_png_bytes(&encode(&raw, s).unwrap()).unwrap().0, raw.data, "{kind:?} {}", s.name);
            }
        }
    }

    #[test]
    fn the_bench_weighs_every_setting_per_output_and_marks_the_one_written() {
        let dir = std::env::temp_dir().join(format!("cloth-gpu-bench-png-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let aux = aux();
        let rgb: Vec<u8> = aux.iter().flat_map(|p| [(p[1] * 255.0) as u8, 0, 0]).collect();
        for kind in [Output::Rgb, Output::Uv] {
            std::fs::create_dir_all(dir.join(kind.dir())).unwrap();
            for id in 0..2 {
                std::fs::write(dir.join(kind.file(id)), outputs::encode(kind, 24, &rgb, Some(&aux)).unwrap()).unwrap();
            }
        }
        let mut rows = Vec::new();
        bench_png(&dir, 5, 1, &mut |r| rows.push(r.clone())).unwrap();
        assert_eq!(rows.len(), 2 * CANDIDATES.len());
        for kind in ["rgb", "uv"] {
            let of: Vec<_> = rows.iter().filter(|r| r.output == kind).collect();
            assert_eq!(of.iter().filter(|r| r.chosen).count(), 1, "{kind}");
            assert!(of.iter().all(|r| r.images == 2 && r.kb_per_image > 0.0));
            assert_eq!((of[0].time_vs_current, of[0].size_vs_current), (1.0, 1.0));
        }
        let empty = dir.join("empty");
        std::fs::create_dir_all(&empty).unwrap();
        assert!(bench_png(&empty, 5, 1, &mut |_| {}).unwrap_err().to_string().contains("no PNG images"));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
