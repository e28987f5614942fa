//! The simulated data set on disk: what training reads back.
//!
//! ```text
//! DIR/index.json                      the index (DatasetIndex): one entry per item, failed items listed
//! DIR/garments/NAME.obj + .garment.json   each garment template (drape_body::garment::file), the
//!                                     vertex order and faces every item of that garment uses
//! DIR/items/ID.pc2                    the frames: PC2 (float32, little endian; formats::cache::pc2),
//!                                     numPoints = garment vertices in template order, one sample per
//!                                     motion frame, metres, Y up, world space of the motion;
//!                                     startFrame = the first motion frame simulated
//! DIR/items/ID.json                   the item's record (ItemRecord), written after its .pc2: an item is
//!                                     complete only when both exist, agree and the .pc2 reads back whole
//! ```
//!
//! The posed body of every frame is not stored: it is the retargeted motion on the body model named in
//! the index (`drape_body::retarget`), deterministic and cheap to recompute. ID is
//! `MOTION__GARMENT__FABRIC` (MOTION the motion file's stem).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::sequence::SequenceQuality;

pub const FORMAT: &str = "drape-sim-dataset";
pub const VERSION: u32 = 1;
pub const INDEX_FILE: &str = "index.json";

#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("{}: {action}: {source}", path.display())]
    Io {
        path: PathBuf,
        action: &'static str,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Json { path: PathBuf, message: String },
}

/// One planned item: a motion, a garment and a fabric.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ItemKey {
    /// The motion file, as given.
    pub motion: String,
    /// Built-in kind or the garment file, as given.
    pub garment: String,
    pub fabric: String,
}

impl ItemKey {
    /// `MOTION__GARMENT__FABRIC`, from file stems, safe as a file name.
    pub fn id(&self) -> String {
        let stem = |s: &str| {
            Path::new(s)
                .file_stem()
                .map_or_else(|| s.to_string(), |x| x.to_string_lossy().into_owned())
                .chars()
                .map(|c| {
                    if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                        c
                    } else {
                        '_'
                    }
                })
                .collect::<String>()
        };
        format!(
            "{}__{}__{}",
            stem(&self.motion),
            stem(&self.garment),
            stem(&self.fabric)
        )
    }
}

/// A finished item, as listed in the index and in its own `items/ID.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ItemRecord {
    pub id: String,
    #[serde(flatten)]
    pub key: ItemKey,
    /// Frames in the cache, and the motion frame of the first.
    pub frames: usize,
    pub first_frame: usize,
    pub fps: f32,
    /// Garment vertices per frame.
    pub vertices: usize,
    /// The frames, relative to the data set folder.
    pub output: String,
    /// The garment template (vertex order, faces), relative to the data set folder.
    pub template: String,
    pub quality: SequenceQuality,
}

/// An item that did not complete.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FailedItem {
    pub id: String,
    #[serde(flatten)]
    pub key: ItemKey,
    pub error: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetIndex {
    pub format: String,
    pub version: u32,
    /// The body model the motions were retargeted onto.
    pub body: String,
    pub items: Vec<ItemRecord>,
    pub failed: Vec<FailedItem>,
}

impl DatasetIndex {
    pub fn new(body: String, items: Vec<ItemRecord>, failed: Vec<FailedItem>) -> Self {
        Self {
            format: FORMAT.into(),
            version: VERSION,
            body,
            items,
            failed,
        }
    }
}

/// Write `value` as pretty JSON to `path` atomically (drape_formats::atomic): a reader never sees a
/// partial file under the final name.
pub fn write_json_atomic<T: Serialize>(path: &Path, value: &T) -> Result<(), DatasetError> {
    let text = serde_json::to_string_pretty(value).map_err(|e| DatasetError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    drape_formats::atomic::write_bytes(path, text.as_bytes()).map_err(|e| DatasetError::Io {
        path: e.path,
        action: e.what,
        source: e.source,
    })
}

pub fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|source| DatasetError::Io {
        path: path.to_path_buf(),
        action: "read",
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| DatasetError::Json {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Whether `record` (read from `dir/items/ID.json`) is a complete item for `key` of `frames` frames
/// starting at `first_frame`: its cache must read back with the right point and sample counts and only
/// finite values. Returns why not.
pub fn verify_item(
    dir: &Path,
    record: &ItemRecord,
    key: &ItemKey,
    first_frame: usize,
    frames: usize,
) -> Result<(), String> {
    if &record.key != key || record.id != key.id() {
        return Err(format!("record is for {:?}, not {:?}", record.key, key));
    }
    if record.frames != frames || record.first_frame != first_frame {
        return Err(format!(
            "record has frames {}..{}, want {}..{}",
            record.first_frame,
            record.first_frame + record.frames,
            first_frame,
            first_frame + frames
        ));
    }
    let path = dir.join(&record.output);
    let cache = drape_formats::cache::read_pc2(&path).map_err(|e| e.to_string())?;
    if cache.num_points != record.vertices || cache.frames.len() != frames {
        return Err(format!(
            "{}: {} points × {} frames, want {} × {frames}",
            path.display(),
            cache.num_points,
            cache.frames.len(),
            record.vertices
        ));
    }
    if cache.start_frame != first_frame as f32 {
        return Err(format!("{}: starts at frame {}", path.display(), cache.start_frame));
    }
    if let Some((f, _)) = cache
        .frames
        .iter()
        .enumerate()
        .find(|(_, fr)| fr.iter().flatten().any(|x| !x.is_finite()))
    {
        return Err(format!("{}: frame {f} is not finite", path.display()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ids_are_file_safe_and_records_round_trip() {
        let key = ItemKey {
            motion: "samples/motions/humanoid3d_walk.txt".into(),
            garment: "my garments/coat v2.obj".into(),
            fabric: "silk".into(),
        };
        assert_eq!(key.id(), "humanoid3d_walk__coat_v2__silk");
        let rec = ItemRecord {
            id: key.id(),
            key: key.clone(),
            frames: 3,
            first_frame: 0,
            fps: 30.0,
            vertices: 2,
            output: "items/x.pc2".into(),
            template: "garments/coat.obj".into(),
            quality: SequenceQuality::default(),
        };
        let dir = std::env::temp_dir().join(format!("drape-sim-dataset-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("r.json");
        write_json_atomic(&p, &rec).unwrap();
        let back: ItemRecord = read_json(&p).unwrap();
        assert_eq!(back, rec);
        // No cache file: the item is not complete, and the reason names the file.
        let why = verify_item(&dir, &rec, &key, 0, 3).unwrap_err();
        assert!(why.contains("x.pc2"), "{why}");
        // A different plan is refused before the cache is read.
        assert!(verify_item(&dir, &rec, &key, 0, 4).unwrap_err().contains("frames"));
        // The same motion stem from another folder has the same id (ids are made of stems) but is
        // another item: its record is not this one's (a resume must simulate it, not skip it).
        let elsewhere = ItemKey {
            motion: "other/humanoid3d_walk.txt".into(),
            ..key.clone()
        };
        assert_eq!(elsewhere.id(), rec.id);
        let why = verify_item(&dir, &rec, &elsewhere, 0, 3).unwrap_err();
        assert!(why.contains("record is for"), "{why}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
