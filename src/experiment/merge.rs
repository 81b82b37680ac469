//! `experiment --merge`: joins the manifests of shard directories (one list rendered with
//! `--shard K/N` on several machines) into one experiment directory, copying the outputs after
//! checking their hashes, and checks that every row of the list was given to exactly one shard.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use super::manifest::{Entry, Manifest};
use super::{sha256_file, ExperimentError, TOOL_VERSION};

/// What a merge found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MergeReport {
    pub shards: usize,
    pub entries: usize,
    /// Rows given to no shard.
    pub missing: Vec<usize>,
    /// Rows given to more than one shard, with the directories.
    pub twice: Vec<(usize, Vec<PathBuf>)>,
    /// Rows that failed in their shard: (row, id, reason).
    pub failed: Vec<(usize, String, String)>,
}

impl MergeReport {
    pub fn is_complete(&self) -> bool {
        self.missing.is_empty() && self.twice.is_empty() && self.failed.is_empty()
    }
}

/// Merges `shards` into `out`. Errors: unreadable or mismatched manifests (different lists),
/// output files whose hash is not the manifest's. Missing, doubled and failed rows are in the
/// report; the merged manifest is written only when no row is missing or doubled.
pub fn merge(out: &Path, shards: &[PathBuf]) -> Result<MergeReport, ExperimentError> {
    let mut manifests = Vec::new();
    for d in shards {
        match Manifest::read(d)? {
            Some(m) => manifests.push((d.clone(), m)),
            None => {
                return Err(ExperimentError::Manifest {
                    path: d.join(super::manifest::JSON_NAME),
                    reason: "no manifest: is this a directory written by `talkinghead experiment`?"
                        .into(),
                })
            }
        }
    }
    let Some((first_dir, first)) = manifests.first() else {
        return Err(ExperimentError::Invalid(
            "no shard directory to merge".into(),
        ));
    };
    for (d, m) in &manifests[1..] {
        if m.stimuli_sha256 != first.stimuli_sha256 || m.total_rows != first.total_rows {
            return Err(ExperimentError::Manifest {
                path: d.join(super::manifest::JSON_NAME),
                reason: format!(
                    "made from another stimulus list ({} rows, sha256 {}) than {} ({} rows, sha256 {})",
                    m.total_rows,
                    m.stimuli_sha256,
                    first_dir.display(),
                    first.total_rows,
                    first.stimuli_sha256
                ),
            });
        }
    }

    let mut report = MergeReport {
        shards: manifests.len(),
        ..MergeReport::default()
    };
    let mut owners: BTreeMap<usize, Vec<PathBuf>> = BTreeMap::new();
    for (d, m) in &manifests {
        for &r in &m.rows {
            owners.entry(r).or_default().push(d.clone());
        }
    }
    for r in 1..=first.total_rows {
        match owners.get(&r) {
            None => report.missing.push(r),
            Some(v) if v.len() > 1 => report.twice.push((r, v.clone())),
            Some(_) => {}
        }
    }

    let mut entries: Vec<Entry> = Vec::new();
    let mut failed = Vec::new();
    for (_, m) in &manifests {
        entries.extend(m.entries.iter().cloned());
        failed.extend(m.failed.iter().cloned());
    }
    entries.sort_by_key(|e| e.row);
    failed.sort_by_key(|f| f.row);
    report.entries = entries.len();
    report.failed = failed
        .iter()
        .map(|f| (f.row, f.id.clone(), f.reason.clone()))
        .collect();
    if !report.missing.is_empty() || !report.twice.is_empty() {
        return Ok(report);
    }

    std::fs::create_dir_all(out).map_err(|e| ExperimentError::io(out, e))?;
    for (d, m) in &manifests {
        for e in &m.entries {
            let src = d.join(&e.output);
            let dst = out.join(&e.output);
            let have = sha256_file(&src)?;
            if have != e.file_sha256 {
                return Err(ExperimentError::Manifest {
                    path: src,
                    reason: format!("its SHA-256 is {have}, the manifest says {}", e.file_sha256),
                });
            }
            let same = dst.is_file() && sha256_file(&dst)? == have;
            if !same {
                std::fs::copy(&src, &dst).map_err(|err| ExperimentError::io(&dst, err))?;
            }
        }
    }
    let merged = Manifest {
        tool_version: TOOL_VERSION.into(),
        ffmpeg_version: first.ffmpeg_version.clone(),
        stimuli: first.stimuli.clone(),
        stimuli_sha256: first.stimuli_sha256.clone(),
        total_rows: first.total_rows,
        shard: String::new(),
        rows: (1..=first.total_rows).collect(),
        entries,
        failed,
    };
    merged.write(out)?;
    Ok(report)
}
