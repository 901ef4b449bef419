//! `merge --format webdataset`: the samples packed into tar shards in the WebDataset layout, so a
//! dataset of millions of samples is thousands of files, not millions.
//!
//! Shard `shards/shard-000000.tar` holds samples in id order, `shard_samples` of them (the last
//! holds the rest). A sample's members share its key, its six-digit id: `000123.png` (rgb),
//! `000123.depth.png`, `000123.mask.png`, `000123.uv.png` (the outputs the run wrote, bytes as
//! `generate` wrote them) and `000123.json` (its `labels.csv` row as an object: numbers as
//! numbers). Headers are fixed (ustar, mode 0644, owner 0, mtime 0), so the same samples make the
//! same tar bytes. The manifest keeps every member's SHA-256 under its folder name (as a folder
//! dataset's) and each tar's in `webdataset.shards_sha256`.

use super::labels::LabelRow;
use super::outputs::Output;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;

/// The folder the tar shards go to.
pub const SHARD_DIR: &str = "shards";

/// How a merged dataset is laid out.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum DatasetFormat {
    /// One PNG per output per sample in its folder (`images/`, `depth/`, ...), as `generate` writes.
    #[default]
    Folder,
    /// Tar shards in the WebDataset layout (`shards/shard-NNNNNN.tar`).
    Webdataset,
}

/// The manifest's `webdataset` entry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WebDatasetDoc {
    /// Samples per tar (the last may hold fewer).
    pub shard_samples: usize,
    /// What a sample's members are.
    pub members: String,
    /// SHA-256 of every tar, by path.
    pub shards_sha256: BTreeMap<String, String>,
}

/// Shard `k`'s path, relative to the dataset folder.
pub fn shard_name(k: usize) -> String {
    format!("{SHARD_DIR}/shard-{k:06}.tar")
}

/// Sample `id`'s member for output `kind`: `000123.png` for rgb, `000123.depth.png` for depth.
pub fn member_name(id: u64, kind: Output) -> String {
    match kind {
        Output::Rgb => format!("{id:06}.png"),
        k => format!("{id:06}.{}.png", k.dir()),
    }
}

/// What a sample's members are, for the manifest.
pub fn members_doc(outputs: &[Output]) -> String {
    let mut parts: Vec<String> = outputs.iter().map(|&k| format!("{} ({:?})", member_name(123, k), k)).collect();
    parts.push("000123.json (the labels.csv row, numbers as numbers)".into());
    format!("per sample, keyed by its six-digit id: {}", parts.join(", "))
}

/// A `labels.csv` row as a JSON object under the header's column names: a field that reads as a
/// finite number is a number, any other a string.
pub fn row_json(line: &str) -> Result<String> {
    let header = LabelRow::header();
    let mut reader = csv::ReaderBuilder::new().has_headers(false).from_reader(line.as_bytes());
    let record = reader
        .records()
        .next()
        .transpose()
        .map_err(|e| Error::InvalidArgument(format!("a labels row: {e}")))?
        .ok_or_else(|| Error::InvalidArgument("an empty labels row".into()))?;
    let mut obj = serde_json::Map::new();
    for (name, field) in header.split(',').zip(record.iter()) {
        // Integers first (a seed is a u64), then finite floats; anything else stays text.
        let value = if let Ok(u) = field.parse::<u64>() {
            serde_json::Value::from(u)
        } else if let Ok(i) = field.parse::<i64>() {
            serde_json::Value::from(i)
        } else {
            match field.parse::<f64>() {
                Ok(f) if f.is_finite() => serde_json::Value::from(f),
                _ => serde_json::Value::from(field),
            }
        };
        obj.insert(name.to_string(), value);
    }
    Ok(serde_json::Value::Object(obj).to_string())
}

/// Appends one member with the fixed header.
pub fn append(tar: &mut tar::Builder<&mut dyn Write>, name: &str, bytes: &[u8]) -> std::io::Result<()> {
    let mut h = tar::Header::new_ustar();
    h.set_path(name)?;
    h.set_size(bytes.len() as u64);
    h.set_mode(0o644);
    h.set_uid(0);
    h.set_gid(0);
    h.set_mtime(0);
    h.set_entry_type(tar::EntryType::Regular);
    h.set_cksum();
    tar.append(&h, bytes)
}
