//! Reading a finished dataset folder back: its manifest (settings, image size) and its label rows.
//! Every error names the file, and for labels the row (1-based, the header is row 1).

use super::labels::Column;
#[cfg(test)]
use super::COLUMNS;
use crate::config::Config;
use crate::render::Camera;
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// One label row, as the learner and the evaluator need it.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    pub id: u64,
    /// Image path relative to the dataset folder.
    pub image: String,
    pub seed: u64,
    pub index: u64,
    /// Grab and drop, pixels (origin top-left, y down, centres at +0.5).
    pub grab_px: [f32; 2],
    pub drop_px: [f32; 2],
    /// Grab and drop, world metres (grab: where the pressed material ended up; drop: its place
    /// on the flat cloth).
    pub grab_m: [f32; 2],
    pub drop_m: [f32; 2],
    pub healthy: bool,
    /// How far the corner ended from where the push should have left it, m (beyond
    /// [`super::labels::CORNER_ERROR_LIMIT`] the push sprang back).
    pub corner_error: f32,
    /// The camera that took it (the manifest's, in datasets made before per-sample cameras).
    pub camera: Camera,
}

/// A dataset folder: where it is, the config it was made with, and its samples in id order.
#[derive(Clone, Debug)]
pub struct DatasetDir {
    pub dir: PathBuf,
    pub config: Config,
    /// Image side, pixels.
    pub size: u32,
    pub samples: Vec<Sample>,
    /// SHA-256 of `labels.csv` as it was read (a training run records it to refuse other data).
    pub labels_sha256: String,
    /// States gathered by `collect` (labelled by the supervisor), not cloths `generate` made: they
    /// train and evaluate, but do not re-simulate from (seed, index).
    pub collected: bool,
    /// For collected states, what the supervisor does from each, in id order (`collected.states`
    /// of the manifest); empty for a generated dataset.
    pub states: Vec<CollectedState>,
}

/// One state `collect` wrote (`collected.states` in its manifest): the cloth it was reached
/// from, the step, its coverage, and the supervisor's action from it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CollectedState {
    pub id: u64,
    /// Id of the cloth in the rolled-out dataset.
    pub source_id: u64,
    /// Steps taken before the state (0: the crumpled cloth).
    pub step: usize,
    pub coverage: f32,
    /// How high the labelled motion lifts, m (0: a press).
    pub lift_m: f32,
    /// The supervisor leaves the cloth alone here: no candidate raises its coverage, or it is
    /// smoothed already. Its grab and drop are then one point. (Absent in sets made before
    /// stops were recorded, which held no such states.)
    #[serde(default)]
    pub stop: bool,
    /// Every motion the supervisor weighed from the state, in its order, each with its best
    /// grasp and the coverage that grasp reached: what else would have smoothed, and how well.
    /// (Empty where the supervisor weighed nothing: `--label first`, or sets made before.)
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub weighed: Vec<WeighedMotion>,
    /// In a policy's rollout, the drag the policy made from the state and the coverage it
    /// reached (absent where it stopped, in the supervisor's rollouts and in older sets).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rolled: Option<WeighedMotion>,
}

/// One motion tried from a state and how it ended ([`CollectedState::weighed`],
/// [`CollectedState::rolled`]), in the state image's pixels as `labels.csv`'s grab and drop are.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WeighedMotion {
    pub grab_px: [f32; 2],
    pub drop_px: [f32; 2],
    /// Its (best) grasp's lift, m (0: a press).
    pub lift_m: f32,
    /// The coverage its outcome reached.
    pub coverage: f32,
}

impl DatasetDir {
    /// Opens `dir`: reads `manifest.json` and `labels.csv` (images are read later, on demand).
    pub fn open(dir: &Path) -> Result<Self> {
        let mpath = dir.join("manifest.json");
        let m = super::Manifest::read(&mpath)?;
        if m.webdataset.is_some() {
            return Err(Error::Dataset(format!(
                "{} holds WebDataset tar shards, which the commands do not read: merge its source shards with --format folder",
                dir.display()
            )));
        }
        let config = m.config;
        let size = m.image.width;
        let lpath = dir.join("labels.csv");
        let text = std::fs::read_to_string(&lpath).map_err(|e| Error::io(&lpath, e))?;
        let samples = parse_labels(&lpath, &text, &config.render.camera)?;
        if samples.is_empty() {
            return Err(Error::format(&lpath, "no samples"));
        }
        let collected = m.collected.is_some();
        let states = m.collected.map(|c| c.states).unwrap_or_default();
        if collected && states.len() != samples.len() {
            return Err(Error::format(
                &mpath,
                format!("collected.states lists {} states, labels.csv {} rows", states.len(), samples.len()),
            ));
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            config,
            size,
            samples,
            labels_sha256: super::sha256_hex(text.as_bytes()),
            collected,
            states,
        })
    }

    /// The table point (world xy, m) under pixel `uv` of sample `s`, at the height the labels are
    /// projected from (the cloth's resting particle height), through that sample's camera.
    pub fn table_point(&self, s: &Sample, uv: [f32; 2]) -> [f32; 2] {
        let p = s.camera.unproject_to_plane(uv, self.size, self.config.sim.material.thickness);
        [p.x, p.y]
    }

    pub fn image_path(&self, s: &Sample) -> PathBuf {
        self.dir.join(&s.image)
    }

    /// Decodes one sample's image (RGB8, `size × size`), checking its size against the manifest.
    pub fn load_image(&self, s: &Sample) -> Result<Vec<u8>> {
        let path = self.image_path(s);
        let (rgb, side) = super::decode_png(&path)?;
        if side != self.size {
            return Err(Error::format(&path, format!("{side}×{side} px, the manifest says {}", self.size)));
        }
        Ok(rgb)
    }
}

/// Parses `labels.csv`.
pub fn read_labels(path: &Path) -> Result<Vec<Sample>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    parse_labels(path, &text, &Camera::default())
}

/// Parses the text of `labels.csv` (`path` names it in errors; rows are counted from the header,
/// row 1); rows without camera columns (made before per-sample cameras) were taken by `camera`.
fn parse_labels(path: &Path, text: &str, camera: &Camera) -> Result<Vec<Sample>> {
    // Flexible: a short row gets an error naming its missing column, not the csv crate's count.
    let mut reader = csv::ReaderBuilder::new().flexible(true).from_reader(text.as_bytes());
    let bad = |row: u64, what: String| Error::format(path, format!("row {row}: {what}"));
    let header = reader.headers().map_err(|e| bad(1, e.to_string()))?.clone();
    let col = |name: &str| {
        header.iter().position(|h| h == name).ok_or_else(|| Error::format(path, format!("no column {name:?}")))
    };
    use Column::*;
    let want = [Id, Image, Seed, Index, GrabU, GrabV, DropU, DropV, GrabX, GrabY, DropX, DropY, Healthy, CornerErrorM]
        .map(Column::name);
    let cols: Vec<usize> = want.iter().map(|w| col(w)).collect::<Result<_>>()?;
    let camera_cols: Option<Vec<usize>> =
        [CameraHeightM, CameraTiltDeg, CameraYawDeg, CameraViewWidthM, CameraTargetXM, CameraTargetYM]
            .iter()
            .map(|c| col(c.name()).ok())
            .collect();
    let mut out = Vec::new();
    for record in reader.records() {
        // The csv crate's errors name the line; a row is its line (blank lines are skipped).
        let f = record.map_err(|e| Error::format(path, e.to_string()))?;
        let row = f.position().map_or(0, |p| p.line());
        let field = |j: usize| -> Result<&str> {
            f.get(cols[j]).ok_or_else(|| bad(row, format!("missing field {} (truncated row?)", want[j])))
        };
        let number = |name: &str, s: &str| -> Result<f32> {
            s.parse::<f32>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(row, format!("{name} = {s:?} is not a number")))
        };
        let num = |j: usize| number(want[j], field(j)?);
        let int = |j: usize| -> Result<u64> {
            let s = field(j)?;
            s.parse().map_err(|_| bad(row, format!("{} = {s:?} is not a whole number", want[j])))
        };
        out.push(Sample {
            id: int(0)?,
            image: field(1)?.to_string(),
            seed: int(2)?,
            index: int(3)?,
            grab_px: [num(4)?, num(5)?],
            drop_px: [num(6)?, num(7)?],
            grab_m: [num(8)?, num(9)?],
            drop_m: [num(10)?, num(11)?],
            healthy: field(12)? == "1",
            corner_error: num(13)?,
            camera: match &camera_cols {
                None => camera.clone(),
                Some(c) => {
                    let v = |j: usize| number(&format!("camera column {}", c[j] + 1), f.get(c[j]).unwrap_or(""));
                    Camera { height: v(0)?, tilt_deg: v(1)?, yaw_deg: v(2)?, view_width: v(3)?, target: [v(4)?, v(5)?] }
                }
            },
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_rows_are_named() {
        let dir = std::env::temp_dir().join(format!("cloth-gpu-reader-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("labels.csv");
        // A dataset from before presets: 27 columns, no camera columns.
        let old = "id,image,seed,index,grab_u,grab_v,drop_u,drop_v,grab_x,grab_y,drop_x,drop_y,push_angle_deg,push_distance_m,press_dx_m,press_dy_m,settled,substeps,corner_error_m,max_strain,max_strain_off_grip,rest_strain,ground_penetration_m,effector_penetration_m,self_intersections,healthy,health_flags";
        assert!(old.split(',').all(|c| COLUMNS.contains(&c)));
        let good = "0,images/000000.png,1,0,10.0,20.0,30.0,40.0,0.01,0.02,0.03,0.04,45.0,0.05,0.001,0.001,1,100,0.001,0.1,0.08,0.05,0.0001,0.0009,0,1,\"\"";
        std::fs::write(&path, format!("{old}\n{good}\n")).unwrap();
        let rows = read_labels(&path).unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0].grab_px, [10.0, 20.0]);
        assert_eq!(rows[0].drop_m, [0.03, 0.04]);
        assert!(rows[0].healthy);
        assert_eq!(rows[0].camera, Camera::default());
        std::fs::write(&path, format!("{old}\n{good}\n0,images/000001.png,1,1,abc")).unwrap();
        let e = read_labels(&path).unwrap_err().to_string();
        assert!(e.contains("row 3") && e.contains("grab_u") && e.contains("labels.csv"), "{e}");
        std::fs::write(&path, format!("{old}\n0,images/000001.png,1,1,1.0,2.0")).unwrap();
        let e = read_labels(&path).unwrap_err().to_string();
        assert!(e.contains("row 2") && e.contains("truncated"), "{e}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
