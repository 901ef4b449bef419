//! `merge`: joins the shards of one `generate --shard K/N` run into one dataset.

use super::labels::{line_id, LabelRow};
use super::manifest::{MadeOn, Manifest, ShardMadeOn};
use super::writer::{check_writable, tally, write_manifest, GenerateSpec, GenerateSummary, Identity, StageTimes, RUN};
use super::{sha256_hex, write_atomic};
use crate::config::Config;
use crate::episode::Stepper;
use crate::infra::io::write_atomic_with;
use crate::{Error, Result};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Joins the shards in `inputs` (each a finished `generate --shard K/N` folder of one run) into `out`,
/// checking every file against its shard's manifest.
/// Needs no adapter: the merged manifest keeps where each shard was made.
pub fn merge(inputs: &[PathBuf], out: &Path) -> Result<GenerateSummary> {
    let t0 = Instant::now();
    if inputs.is_empty() {
        return Err(Error::Config("merge needs at least one shard folder".into()));
    }
    let mut base: Option<Identity> = None;
    let mut seen = std::collections::BTreeSet::new();
    // Nothing per sample is held but its files' checked hashes (the merged manifest lists them):
    // the shards are read three times (checked, copied, their labels merged in id order).
    let (mut rows, mut tallies) = (0usize, (0u64, 0u64, 0u64));
    let mut files = std::collections::BTreeMap::new();
    let mut made_on = Vec::new();
    for dir in inputs {
        let read = |name: &str| std::fs::read_to_string(dir.join(name)).map_err(|e| Error::io(dir.join(name), e));
        let id: Identity =
            serde_json::from_str(&read(RUN)?).map_err(|e| Error::format(dir.join(RUN), e.to_string()))?;
        let shard = id.shard.ok_or_else(|| Error::Dataset(format!("{} is not a shard", dir.display())))?;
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
        if !seen.insert(shard.k) || shard.n != id.shard.map(|s| s.n).unwrap_or(0) {
            return Err(Error::Dataset(format!("shard {}/{} given twice", shard.k, shard.n)));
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
    write_atomic(&out.join(RUN), spec.identity().to_json().as_bytes())?;
    merge_labels(inputs, &out.join("labels.csv"))?;
    write_manifest(&MadeOn::Shards(made_on), &spec, out, &ids, files)?;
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

/// Writes the shards' `labels.csv` rows into `out` in id order: each shard's are sorted, so a
/// k-way merge reads one line of each at a time.
fn merge_labels(inputs: &[PathBuf], out: &Path) -> Result<()> {
    use std::cmp::Reverse;
    let mut readers = Vec::new();
    for dir in inputs {
        let path = dir.join("labels.csv");
        let f = std::fs::File::open(&path).map_err(|e| Error::io(&path, e))?;
        let mut lines = std::io::BufReader::new(f).lines();
        lines.next(); // the header, checked already
        readers.push((path, lines));
    }
    let next = |k: usize, readers: &mut Vec<(PathBuf, std::io::Lines<std::io::BufReader<std::fs::File>>)>| {
        let (path, lines) = &mut readers[k];
        match lines.next() {
            None => Ok(None),
            Some(line) => {
                let line = line.map_err(|e| Error::io(&*path, e))?;
                let id = line_id(&line).ok_or_else(|| Error::format(&*path, format!("bad row {line:?}")))?;
                Ok(Some((id, line)))
            }
        }
    };
    let mut heap = std::collections::BinaryHeap::new();
    for k in 0..readers.len() {
        if let Some((id, line)) = next(k, &mut readers)? {
            heap.push(Reverse((id, k, line)));
        }
    }
    let mut failed = None;
    write_atomic_with(out, |w| {
        writeln!(w, "{}", LabelRow::header())?;
        while let Some(Reverse((_, k, line))) = heap.pop() {
            writeln!(w, "{line}")?;
            match next(k, &mut readers) {
                Ok(Some((id, line))) => heap.push(Reverse((id, k, line))),
                Ok(None) => {}
                Err(e) => {
                    failed = Some(e);
                    return Err(std::io::Error::other("a shard's labels could not be read"));
                }
            }
        }
        Ok(())
    })
    .map_err(|e| failed.take().unwrap_or(e))
}
