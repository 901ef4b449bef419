//! `manifest.json`, typed: what `generate`, `merge` and `collect` write beside a dataset's
//! images and labels, and what [`super::DatasetDir`] reads back.
//!
//! It is written through a `serde_json::Value`, as every manifest so far: keys sorted at every
//! level and floats as JSON doubles, so the same dataset keeps the same manifest bytes.

use super::reader::CollectedState;
use super::writer::Shard;
use crate::config::Config;
use crate::infra::machine::Machine;
use crate::render::Camera;
use crate::{Error, Result};
use serde::{Deserialize, Deserializer, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// A dataset's `manifest.json`. Generated and merged datasets carry the generation's fields
/// (`seed` … `shard`), a collected one `collected`; `None` keys are left out. Reading needs
/// `config` and `image.width` alone (what datasets of every revision hold); the rest defaults.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// "cloth-gpu".
    #[serde(default)]
    pub tool: String,
    #[serde(default)]
    pub version: String,
    #[serde(default)]
    pub git_commit: String,
    /// [`super::DATA_REVISION`] of the program that wrote it (0 before it was recorded).
    #[serde(default)]
    pub data_revision: u32,
    /// Settings (recorded configs of earlier versions read with the defaults they ran with).
    #[serde(deserialize_with = "recorded_config")]
    pub config: Config,
    #[serde(default)]
    pub samples: usize,
    pub image: ImageFormat,
    #[serde(default)]
    pub labels: LabelsDoc,
    /// SHA-256 of every file of the dataset but the manifest, by path.
    #[serde(default)]
    pub files_sha256: BTreeMap<String, String>,
    /// Where the samples were made: one machine, or one per shard of a merged set.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub made_on: Option<MadeOn>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instances: Option<u64>,
    /// The preset's name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<String>,
    /// The slice of a sharded run (a generated set has the key, null when whole).
    #[serde(default, deserialize_with = "present", skip_serializing_if = "Option::is_none")]
    pub shard: Option<Option<Shard>>,
    /// What each output folder holds, by folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outputs: Option<BTreeMap<String, String>>,
    /// The one camera, or a note that each sample has its own (then in `cameras`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraField>,
    /// Every sample's camera, when each has its own (a generated set has the key, null when one
    /// camera took them all).
    #[serde(default, deserialize_with = "present", skip_serializing_if = "Option::is_none")]
    pub cameras: Option<Option<Vec<CameraRecord>>>,
    /// What `collect` rolled out and how it labelled (collected sets only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collected: Option<Collected>,
    /// The tar shards of a set merged with `--format webdataset` (its samples are in them, not in
    /// folders).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub webdataset: Option<super::webdataset::WebDatasetDoc>,
}

/// The images' format.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImageFormat {
    pub width: u32,
    #[serde(default)]
    pub height: u32,
    #[serde(default)]
    pub channels: u32,
    #[serde(default)]
    pub format: String,
    #[serde(default)]
    pub pixel_convention: String,
}

impl ImageFormat {
    /// Square RGB8 PNGs of side `size`.
    pub fn rgb_png(size: u32) -> Self {
        Self {
            width: size,
            height: size,
            channels: 3,
            format: "png".into(),
            pixel_convention: "origin top-left, x right, y down, pixel centres at +0.5".into(),
        }
    }
}

/// What the label columns mean.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LabelsDoc {
    pub columns: Vec<String>,
    pub grab: String,
    pub drop: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub push_sequence: Option<String>,
    /// Collected sets: what the columns other than grab and drop hold.
    #[serde(rename = "other columns", default, skip_serializing_if = "Option::is_none")]
    pub other_columns: Option<String>,
    /// The height (m) the labels are projected from.
    pub label_height_m: f32,
}

/// Where samples were made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum MadeOn {
    One(Machinery),
    /// A merged set: each shard's.
    Shards(Vec<ShardMadeOn>),
}

/// The adapter and machine that made a set. Not who stepped it: both steppers write the same
/// bytes, and `auto` decides by a timing, so recording it would make two identical runs'
/// manifests differ.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Machinery {
    pub adapter: String,
    pub machine: Machine,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardMadeOn {
    /// "k/n".
    pub shard: String,
    pub made_on: Machinery,
}

/// The manifest's `camera`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum CameraField {
    One(CameraRecord),
    /// Each sample has its own: a note pointing at `cameras` and the rows' camera columns.
    PerSample(String),
}

/// One camera as a robot stack wants it: intrinsics, extrinsics and the clip-space matrix.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CameraRecord {
    /// The sample it took (per-sample cameras only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<u64>,
    pub intrinsics: Intrinsics,
    pub extrinsics: Extrinsics,
    pub view_proj_col_major: [f32; 16],
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: u32,
    pub height: u32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Extrinsics {
    pub position_m: [f32; 3],
    pub looks_at_m: [f32; 3],
    pub tilt_deg: f32,
    pub yaw_deg: f32,
    pub view_matrix_col_major: [f32; 16],
}

impl CameraRecord {
    /// `cam` taking square images of side `size`.
    pub fn new(cam: &Camera, size: u32, id: Option<u64>) -> Self {
        let (f, c) = (cam.focal_px(size), size as f32 * 0.5);
        Self {
            id,
            intrinsics: Intrinsics { fx: f, fy: f, cx: c, cy: c, width: size, height: size },
            extrinsics: Extrinsics {
                position_m: cam.position().to_array(),
                looks_at_m: [cam.target[0], cam.target[1], 0.0],
                tilt_deg: cam.tilt_deg,
                yaw_deg: cam.yaw_deg,
                view_matrix_col_major: cam.view().to_cols_array(),
            },
            view_proj_col_major: cam.view_proj().to_cols_array(),
        }
    }
}

/// What `collect` did (`collected` in its manifest).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Collected {
    /// The dataset rolled out, and the SHA-256 of its labels.
    pub from: String,
    pub from_labels_sha256: String,
    /// Who rolled out ("supervisor", "model"), and which of the supervisor's motions labels a
    /// state ("chosen", "first"): the names `collect` takes.
    pub rolled_by: String,
    pub label: String,
    /// The rolled-out model's card (`model.json` of its run), null for the supervisor.
    pub model: Option<serde_json::Value>,
    pub steps: usize,
    /// The supervisor grabbed only what the camera sees (`collect --supervisor-sees`); absent:
    /// what its particles' layers call on top.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub supervisor_sees: bool,
    /// What the supervisor does from each state, in id order.
    pub states: Vec<CollectedState>,
}

impl Manifest {
    /// A manifest of this program's with its common fields; the rest left out.
    pub fn new(config: &Config, image: ImageFormat, labels: LabelsDoc) -> Self {
        Self {
            tool: "cloth-gpu".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            git_commit: option_env!("CLOTH_GPU_GIT_COMMIT").unwrap_or("unknown").into(),
            data_revision: super::DATA_REVISION,
            config: config.clone(),
            samples: 0,
            image,
            labels,
            files_sha256: BTreeMap::new(),
            made_on: None,
            seed: None,
            instances: None,
            preset: None,
            shard: None,
            outputs: None,
            camera: None,
            cameras: None,
            collected: None,
            webdataset: None,
        }
    }

    /// The JSON text written (keys sorted, floats as doubles: see the module's note).
    pub fn to_json(&self) -> String {
        let value = serde_json::to_value(self).expect("a manifest serialises");
        serde_json::to_string_pretty(&value).expect("a JSON value serialises")
    }

    /// Reads `path`. A manifest this version cannot read names the revision that wrote it.
    pub fn read(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::parse(path, &text)
    }

    /// Parses the text of `path`.
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let bad = |what: String| Error::format(path, what);
        serde_json::from_str(text).map_err(|e| {
            if e.is_syntax() || e.is_eof() {
                return bad(format!("not valid JSON ({e}); is the dataset finished?"));
            }
            // Valid JSON of another shape: which revision wrote it says why.
            #[derive(Deserialize)]
            struct Revision {
                #[serde(default)]
                data_revision: u32,
            }
            let revision = serde_json::from_str::<Revision>(text).map_or(0, |r| r.data_revision);
            if revision == super::DATA_REVISION {
                bad(e.to_string())
            } else {
                bad(format!(
                    "{e}: written under data revision {revision}, this cloth-gpu reads revision {}; regenerate the dataset",
                    super::DATA_REVISION
                ))
            }
        })
    }
}

/// A key that may be absent (`None`) or present and null (`Some(None)`).
fn present<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> std::result::Result<Option<Option<T>>, D::Error> {
    Option::<T>::deserialize(d).map(Some)
}

/// A recorded config, with the defaults of settings added since ([`Config::from_json`]).
fn recorded_config<'de, D: Deserializer<'de>>(d: D) -> std::result::Result<Config, D::Error> {
    let value = serde_json::Value::deserialize(d)?;
    Config::from_json(&value).map_err(serde::de::Error::custom)
}

#[cfg(test)]
mod tests {
    use super::super::reader::WeighedMotion;
    use super::*;

    fn labels() -> LabelsDoc {
        LabelsDoc {
            columns: vec!["id".into(), "image".into()],
            grab: "grab".into(),
            drop: "drop".into(),
            push_sequence: Some("pushes".into()),
            other_columns: None,
            label_height_m: 0.0005,
        }
    }

    #[test]
    fn a_manifest_reads_back_into_its_type_and_keeps_null_keys_apart_from_absent_ones() {
        let config = Config::default();
        let cam = CameraRecord::new(&config.render.camera, 64, None);
        let generated = Manifest {
            samples: 2,
            seed: Some(1),
            instances: Some(2),
            preset: Some("paper".into()),
            shard: Some(None),
            outputs: Some([("images".to_string(), "RGB8".to_string())].into()),
            camera: Some(CameraField::One(cam.clone())),
            cameras: Some(None),
            made_on: Some(MadeOn::One(Machinery { adapter: "lavapipe".into(), machine: Machine::this() })),
            files_sha256: [("labels.csv".to_string(), "00".to_string())].into(),
            ..Manifest::new(&config, ImageFormat::rgb_png(64), labels())
        };
        let text = generated.to_json();
        let back = Manifest::parse(Path::new("manifest.json"), &text).unwrap();
        assert_eq!(back, generated);
        assert_eq!(back.to_json(), text, "the same bytes again");
        // Written as every manifest so far: keys sorted, a whole set's shard and one camera's
        // `cameras` null.
        let keys: Vec<&str> =
            text.lines().filter(|l| l.starts_with("  \"")).map(|l| l[3..].split('"').next().unwrap()).collect();
        let mut sorted = keys.clone();
        sorted.sort();
        assert_eq!(keys, sorted);
        assert!(text.contains("\"shard\": null") && text.contains("\"cameras\": null"), "{text}");
        // A collected set carries none of the generation's keys.
        let collected = Manifest {
            collected: Some(Collected {
                from: "data/test".into(),
                from_labels_sha256: "ab".into(),
                rolled_by: "supervisor".into(),
                label: "chosen".into(),
                model: None,
                steps: 1,
                supervisor_sees: false,
                states: vec![CollectedState {
                    id: 0,
                    source_id: 3,
                    step: 0,
                    coverage: 0.8,
                    lift_m: 0.0,
                    stop: false,
                    weighed: vec![WeighedMotion {
                        grab_px: [10.0, 20.5],
                        drop_px: [30.0, 4.0],
                        lift_m: 0.015,
                        coverage: 0.9,
                    }],
                    rolled: Some(WeighedMotion {
                        grab_px: [1.0, 2.0],
                        drop_px: [3.0, 4.0],
                        lift_m: 0.0,
                        coverage: 0.7,
                    }),
                }],
            }),
            ..Manifest::new(&config, ImageFormat::rgb_png(64), labels())
        };
        let text = collected.to_json();
        assert!(!text.contains("\"shard\"") && !text.contains("\"cameras\"") && !text.contains("made_on"), "{text}");
        assert_eq!(Manifest::parse(Path::new("m.json"), &text).unwrap(), collected);
    }

    #[test]
    fn a_manifest_of_another_revision_is_refused_naming_both_revisions() {
        let config = Config::default();
        let mut value = serde_json::to_value(Manifest::new(&config, ImageFormat::rgb_png(64), labels())).unwrap();
        value["data_revision"] = 2.into();
        value.as_object_mut().unwrap().remove("image");
        let e = Manifest::parse(Path::new("old/manifest.json"), &value.to_string()).unwrap_err().to_string();
        assert!(e.contains("old/manifest.json") && e.contains("revision 2") && e.contains("image"), "{e}");
        assert!(e.contains(&format!("revision {}", crate::dataset::DATA_REVISION)), "{e}");
        let e = Manifest::parse(Path::new("m.json"), "{ not json").unwrap_err().to_string();
        assert!(e.contains("not valid JSON"), "{e}");
    }
}
