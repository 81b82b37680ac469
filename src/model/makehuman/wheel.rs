//! Reading files straight out of the `anny` wheel (a zip archive), without unpacking it.
//!
//! MakeHuman's anatomy targets are gzip-compressed inside the wheel (`*.target.gz`); the Face
//! Units are plain text. [`Wheel::read_text`] hides the difference.

use std::io::Read;
use std::path::{Path, PathBuf};

use super::ImportError;

/// The root of the data inside the wheel.
pub const DATA: &str = "anny/data";

/// An opened wheel.
pub struct Wheel {
    path: PathBuf,
    archive: zip::ZipArchive<std::fs::File>,
}

impl Wheel {
    /// Opens `path` as a zip archive; a missing file or a non-zip is an error naming it.
    pub fn open(path: &Path) -> Result<Wheel, ImportError> {
        let file = std::fs::File::open(path).map_err(|source| ImportError::Open {
            path: path.to_path_buf(),
            source,
        })?;
        let archive = zip::ZipArchive::new(file).map_err(|e| ImportError::NotZip {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Ok(Wheel {
            path: path.to_path_buf(),
            archive,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The bytes of the member `name` (relative to the wheel root), gunzipped if it ends in `.gz`.
    pub fn read_bytes(&mut self, name: &str) -> Result<Vec<u8>, ImportError> {
        let missing = || ImportError::Missing {
            wheel: self.path.clone(),
            member: name.to_string(),
        };
        let mut raw = Vec::new();
        {
            let mut entry = match self.archive.by_name(name) {
                Ok(e) => e,
                Err(zip::result::ZipError::FileNotFound) => return Err(missing()),
                Err(e) => {
                    return Err(ImportError::Member {
                        wheel: self.path.clone(),
                        member: name.to_string(),
                        reason: e.to_string(),
                    })
                }
            };
            entry
                .read_to_end(&mut raw)
                .map_err(|e| ImportError::Member {
                    wheel: self.path.clone(),
                    member: name.to_string(),
                    reason: e.to_string(),
                })?;
        }
        if name.ends_with(".gz") {
            let mut out = Vec::new();
            flate2::read::GzDecoder::new(&raw[..])
                .read_to_end(&mut out)
                .map_err(|e| ImportError::Member {
                    wheel: self.path.clone(),
                    member: name.to_string(),
                    reason: format!("not gzip data: {e}"),
                })?;
            Ok(out)
        } else {
            Ok(raw)
        }
    }

    /// The member as UTF-8 text.
    pub fn read_text(&mut self, name: &str) -> Result<String, ImportError> {
        let bytes = self.read_bytes(name)?;
        String::from_utf8(bytes).map_err(|_| ImportError::Member {
            wheel: self.path.clone(),
            member: name.to_string(),
            reason: "not UTF-8 text".to_string(),
        })
    }

    /// Member names that start with `prefix` and end with `suffix`, sorted.
    pub fn names(&self, prefix: &str, suffix: &str) -> Vec<String> {
        let mut v: Vec<String> = self
            .archive
            .file_names()
            .filter(|n| n.starts_with(prefix) && n.ends_with(suffix))
            .map(str::to_string)
            .collect();
        v.sort();
        v
    }
}
