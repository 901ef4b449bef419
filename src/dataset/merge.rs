//! `merge`: joins the shards of one `generate --shard K/N` run into one dataset, as folders or
//! as WebDataset tar shards ([`super::webdataset`]).

use super::labels::{line_id, LabelRow};
use super::manifest::{MadeOn, Manifest, ShardMadeOn};
use super::webdataset::{self, DatasetFormat, WebDatasetDoc};
use super::writer::{check_writable, tally, write_manifest, GenerateSpec, GenerateSummary, Identity, StageTimes, RUN};
use super::{sha256_hex, write_atomic};
use crate::config::Config;
use crate::episode::Stepper;
use crate::infra::io::write_atomic_with;
use crate::{Error, Result};
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How `merge` writes: as folders, or as tar shards of `shard_samples` samples each.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MergeOptions {
    pub format: DatasetFormat,
    pub shard_samples: usize,
}

impl Default for MergeOptions {
    fn default() -> Self {
        Self { format: DatasetFormat::Folder, shard_samples: 1000 }
    }
}

/// Joins the shards in `inputs` (each a finished `generate --shard K/N` folder of one run, or one
/// whole `generate` folder) into `out`, checking every file against its shard's manifest.
/// Needs no adapter: the merged manifest keeps where each shard was made.
pub fn merge(inputs: &[PathBuf], out: &Path, opts: &MergeOptions) -> Result<GenerateSummary> {
    let t0 = Instant::now();
    if inputs.is_empty() {
        return Err(Error::Config("merge needs at least one shard folder".into()));
    }
    if opts.shard_samples == 0 {
        return Err(Error::Config("--shard-samples must be at least 1".into()));
    }
    let mut base: Option<Identity> = None;
    let mut seen = std::collections::BTreeSet::new();
    let mut count: Option<u64> = None;
    // Nothing per sample is held but its files' checked hashes (the merged manifest lists them):
    // the shards are read three times (checked, copied, their labels merged in id order).
    let (mut rows, mut tallies) = (0usize, (0u64, 0u64, 0u64));
    let mut files = std::collections::BTreeMap::new();
    let mut made_on = Vec::new();
    for dir in inputs {
        let read = |name: &str| std::fs::read_to_string(dir.join(name)).map_err(|e| Error::io(dir.join(name), e));
        let id: Identity =
            serde_json::from_str(&read(RUN)?).map_err(|e| Error::format(dir.join(RUN), e.to_string()))?;
        // A whole run is its own one shard (packed into tars, say).
        let shard = id.shard.unwrap_or(super::Shard { k: 0, n: 1 });
        if id.data_revision != super::DATA_REVISION {
            // The merged dataset is labelled with this revision; its samples would not be.
            return Err(Error::Dataset(format!(
                "{} was made by another revision of the simulator ({}, this one is {}): regenerate it",
                dir.display(),
                id.data_revision,
                super::DATA_REVISION
            )));
        }
        let manifest = Manifest::read(&dir.join("manifest.json"))?;
        match manifest.made_on {
            Some(MadeOn::One(m)) => made_on.push(ShardMadeOn { shard: format!("{}/{}", shard.k, shard.n), made_on: m }),
            other => {
                return Err(Error::format(
                    dir.join("manifest.json"),
                    format!("a shard's manifest names the machine that made it, not {other:?}"),
                ))
            }
        }
        let mut whole = id.clone();
        whole.shard = None;
        match &base {
            None => base = Some(whole),
            Some(b) if b.to_json() != whole.to_json() => {
                return Err(Error::Dataset(format!(
                    "{} was made with other settings than {}",
                    dir.display(),
                    inputs[0].display()
                )))
            }
            _ => {}
        }
        if !seen.insert(shard.k) {
            return Err(Error::Dataset(format!("shard {}/{} given twice", shard.k, shard.n)));
        }
        // Shards of one split only: 0/2 with 1/3 could add up to the right count.
        match count {
            None => count = Some(shard.n),
            Some(n) if n != shard.n => {
                return Err(Error::Dataset(format!(
                    "{} is shard {}/{}, the first shard is one of {n}",
                    dir.display(),
                    shard.k,
                    shard.n
                )))
            }
            _ => {}
        }
        let mut sums = manifest.files_sha256;
        let labels = read("labels.csv")?;
        // Rows are joined under this version's header: a shard with other columns (made by
        // another version) would be misread, so it is refused.
        if labels.lines().next() != Some(LabelRow::header().as_str()) {
            return Err(Error::format(
                dir.join("labels.csv"),
                "its columns are not the ones this version of cloth-gpu writes",
            ));
        }
        for line in labels.lines().skip(1) {
            let rid =
                line_id(line).ok_or_else(|| Error::format(dir.join("labels.csv"), format!("bad row {line:?}")))?;
            if rid % shard.n != shard.k {
                return Err(Error::format(
                    dir.join("labels.csv"),
                    format!("sample {rid} is not one of shard {}/{}", shard.k, shard.n),
                ));
            }
            for kind in &id.outputs {
                let name = kind.file(rid);
                let bytes = std::fs::read(dir.join(&name)).map_err(|e| Error::io(dir.join(&name), e))?;
                let sum = sha256_hex(&bytes);
                if sums.remove(&name).as_ref() != Some(&sum) {
                    return Err(Error::format(dir.join(&name), "checksum does not match its manifest"));
                }
                files.insert(name, sum);
            }
            rows += 1;
        }
        let t = tally(labels.lines().skip(1));
        tallies = (tallies.0 + t.0, tallies.1 + t.1, tallies.2 + t.2);
        if seen.len() as u64 > shard.n {
            return Err(Error::Dataset("more shards than the run has".into()));
        }
    }
    let identity = base.expect("at least one input");
    let n = inputs.len() as u64;
    let config = Config::from_json(&identity.config)?;
    let spec =
        GenerateSpec { outputs: identity.outputs, ..GenerateSpec::new(config, identity.seed, identity.instances) };
    let ids = spec.ids();
    if rows != ids.len() {
        return Err(Error::Dataset(format!(
            "the shards hold {rows} of {} samples (all {n} shards are needed)",
            ids.len()
        )));
    }
    check_writable(out)?;
    let doc = match opts.format {
        DatasetFormat::Folder => {
            for kind in &spec.outputs {
                std::fs::create_dir_all(out.join(kind.dir())).map_err(|e| Error::io(out.join(kind.dir()), e))?;
            }
            // Every shard checked whole before anything is written; then copied file by file.
            for dir in inputs {
                for rid in shard_ids(dir)? {
                    for kind in &spec.outputs {
                        let name = kind.file(rid);
                        let bytes = std::fs::read(dir.join(&name)).map_err(|e| Error::io(dir.join(&name), e))?;
                        write_atomic(&out.join(&name), &bytes)?;
                    }
                }
            }
            None
        }
        DatasetFormat::Webdataset => Some(write_tars(inputs, out, &spec.outputs, opts.shard_samples)?),
    };
    write_atomic(&out.join(RUN), spec.identity().to_json().as_bytes())?;
    let mut rows = RowMerger::open(inputs)?;
    write_atomic_with(&out.join("labels.csv"), |w| {
        writeln!(w, "{}", LabelRow::header())?;
        while let Some((_, _, line)) = rows.next()? {
            writeln!(w, "{line}")?;
        }
        Ok(())
    })
    .map_err(|e| rows.failure.take().unwrap_or(e))?;
    write_manifest(&MadeOn::Shards(made_on), &spec, out, &ids, files, doc)?;
    let (settled, flagged, crossing) = tallies;
    Ok(GenerateSummary {
        samples: ids.len() as u64,
        written: ids.len() as u64,
        resumed: 0,
        flagged,
        settled,
        crossing,
        times: StageTimes { total_s: t0.elapsed().as_secs_f64(), ..Default::default() },
        stepper: Stepper::Auto,
    })
}

/// The sample ids of a (checked) shard, in its row order.
fn shard_ids(dir: &Path) -> Result<Vec<u64>> {
    let path = dir.join("labels.csv");
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    text.lines().skip(1).map(|l| line_id(l).ok_or_else(|| Error::format(&path, format!("bad row {l:?}")))).collect()
}

/// Packs the shards' samples into tars of `per` samples in id order under `out/shards`; returns
/// the manifest's entry. One sample's files are held at a time.
fn write_tars(inputs: &[PathBuf], out: &Path, outputs: &[super::Output], per: usize) -> Result<WebDatasetDoc> {
    let dir = out.join(webdataset::SHARD_DIR);
    std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
    let mut rows = RowMerger::open(inputs)?;
    let mut shards_sha256 = std::collections::BTreeMap::new();
    for k in 0.. {
        if rows.peek_done() {
            break;
        }
        let name = webdataset::shard_name(k);
        let path = out.join(&name);
        let mut hasher = HashingWriter::default();
        write_atomic_with(&path, |w| {
            let mut both = Tee(w, &mut hasher);
            let mut tar = tar::Builder::new(&mut both as &mut dyn Write);
            for _ in 0..per {
                let Some((id, shard, line)) = rows.next()? else { break };
                for &kind in outputs {
                    let file = inputs[shard].join(kind.file(id));
                    let bytes = std::fs::read(&file)
                        .map_err(|e| std::io::Error::new(e.kind(), format!("{}: {e}", file.display())))?;
                    webdataset::append(&mut tar, &webdataset::member_name(id, kind), &bytes)?;
                }
                let json = webdataset::row_json(&line).map_err(std::io::Error::other)?;
                webdataset::append(&mut tar, &format!("{id:06}.json"), json.as_bytes())?;
            }
            tar.finish()
        })
        .map_err(|e| rows.failure.take().unwrap_or(e))?;
        shards_sha256.insert(name, hasher.hex());
    }
    Ok(WebDatasetDoc { shard_samples: per, members: webdataset::members_doc(outputs), shards_sha256 })
}

/// A writer that passes bytes on and hashes them.
struct Tee<'a>(&'a mut dyn Write, &'a mut HashingWriter);

impl Write for Tee<'_> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.0.write(buf)?;
        self.1.write_all(&buf[..n])?;
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()
    }
}

/// SHA-256 of everything written to it.
#[derive(Default)]
struct HashingWriter(sha2::Sha256);

impl HashingWriter {
    fn hex(self) -> String {
        use sha2::Digest;
        super::hex(&self.0.finalize())
    }
}

impl Write for HashingWriter {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        sha2::Digest::update(&mut self.0, buf);
        Ok(buf.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

type Lines = std::io::Lines<std::io::BufReader<std::fs::File>>;

/// The shards' `labels.csv` rows in id order: each shard's are sorted, so a k-way merge reads one
/// line of each at a time. A read failure ends the stream with an `io::Error` and is kept in
/// `failure`, naming the file.
struct RowMerger {
    readers: Vec<(PathBuf, Lines)>,
    heap: std::collections::BinaryHeap<std::cmp::Reverse<(u64, usize, String)>>,
    failure: Option<Error>,
}

impl RowMerger {
    fn open(inputs: &[PathBuf]) -> Result<Self> {
        let mut m = Self { readers: Vec::new(), heap: Default::default(), failure: None };
        for dir in inputs {
            let path = dir.join("labels.csv");
            let f = std::fs::File::open(&path).map_err(|e| Error::io(&path, e))?;
            // A small buffer each: a thousand shards are open at once (a row is ~400 bytes).
            let mut lines = std::io::BufReader::with_capacity(2048, f).lines();
            lines.next(); // the header, checked already
            m.readers.push((path, lines));
        }
        for k in 0..m.readers.len() {
            if let Some((id, line)) = m.read(k)? {
                m.heap.push(std::cmp::Reverse((id, k, line)));
            }
        }
        Ok(m)
    }

    fn read(&mut self, k: usize) -> Result<Option<(u64, String)>> {
        let (path, lines) = &mut self.readers[k];
        match lines.next() {
            None => Ok(None),
            Some(line) => {
                let line = line.map_err(|e| Error::io(&*path, e))?;
                let id = line_id(&line).ok_or_else(|| Error::format(&*path, format!("bad row {line:?}")))?;
                Ok(Some((id, line)))
            }
        }
    }

    fn peek_done(&self) -> bool {
        self.heap.is_empty()
    }

    /// The next row (id, shard index, line), or `None` after the last.
    fn next(&mut self) -> std::io::Result<Option<(u64, usize, String)>> {
        let Some(std::cmp::Reverse((id, k, line))) = self.heap.pop() else { return Ok(None) };
        match self.read(k) {
            Ok(Some((nid, nline))) => self.heap.push(std::cmp::Reverse((nid, k, nline))),
            Ok(None) => {}
            Err(e) => {
                self.failure = Some(e);
                return Err(std::io::Error::other("a shard's labels could not be read"));
            }
        }
        Ok(Some((id, k, line)))
    }
}
