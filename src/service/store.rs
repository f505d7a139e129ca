//! What survives a restart under `trirad serve --data-dir DIR`: each uploaded scene and each
//! render as one record file, `DIR/scenes/{id}.rec` and `DIR/renders/{id}.rec`.
//!
//! # Records
//! A record is the magic line `trirad-record 1\n`, a little-endian `u32` count of parts, each
//! part as a little-endian `u64` length and its bytes, then the SHA-256 of everything before it.
//! Part 0 is a JSON header; a scene's part 1 is the uploaded file as sent, a render's parts 1 to 3
//! its PNG, EXR and mesh picture (empty when it has none). The digest tells a whole record from a
//! truncated or damaged one without trusting any length in it.
//!
//! # Writes
//! A record is written to a temporary file in its own folder, synced, renamed over its name and
//! the folder synced: a reader (or a restart after `kill -9`) sees the old record or the new one,
//! never half of one. At start, temporary files (a write cut short) are deleted; a record that
//! does not read back is skipped with a warning and left where it is for its operator.
//!
//! Without a data folder the store keeps nothing and every call is a no-op.

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use sha2::{Digest, Sha256};

const MAGIC: &[u8; 16] = b"trirad-record 1\n";
const DIGEST: usize = 32;
/// Marks a file being written; ids never hold a dot, so no record is taken for one.
const TEMP: &str = ".tmp-";

/// The two kinds of record, each in its own folder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Uploaded scenes.
    Scene,
    /// Renders.
    Render,
}

impl Kind {
    fn folder(self) -> &'static str {
        match self {
            Kind::Scene => "scenes",
            Kind::Render => "renders",
        }
    }
}

/// One record read back: its id (the file name) and its parts.
pub struct Record {
    /// The id the file is named after.
    pub id: String,
    /// The parts, the JSON header first.
    pub parts: Vec<Vec<u8>>,
}

/// The record files of one data folder, or nothing.
pub struct Store {
    dir: Option<PathBuf>,
    temp_seq: AtomicU64,
}

impl Store {
    /// A store that keeps nothing (no `--data-dir`).
    pub fn memory() -> Store {
        Store { dir: None, temp_seq: AtomicU64::new(0) }
    }

    /// The store under `dir`, made if missing; temporary files of cut-short writes are deleted.
    pub fn open(dir: &Path) -> Result<Store, StoreError> {
        for kind in [Kind::Scene, Kind::Render] {
            let sub = dir.join(kind.folder());
            let folder = |source| StoreError::Folder { path: sub.clone(), source };
            fs::create_dir_all(&sub).map_err(folder)?;
            let entries = fs::read_dir(&sub).map_err(folder)?;
            for entry in entries.flatten() {
                let name = entry.file_name();
                if name.to_string_lossy().contains(TEMP) {
                    let path = entry.path();
                    match fs::remove_file(&path) {
                        Ok(()) => {
                            tracing::info!(file = %path.display(), "deleted a record cut short by a stop")
                        }
                        Err(e) => {
                            tracing::warn!(file = %path.display(), "cannot delete a cut-short record: {e}")
                        }
                    }
                }
            }
        }
        Ok(Store { dir: Some(dir.to_path_buf()), temp_seq: AtomicU64::new(0) })
    }

    /// True when records are kept on disk.
    pub fn is_persistent(&self) -> bool {
        self.dir.is_some()
    }

    fn path(&self, kind: Kind, id: &str) -> Option<PathBuf> {
        let dir = self.dir.as_ref()?;
        valid_id(id).then(|| dir.join(kind.folder()).join(format!("{id}.rec")))
    }

    /// Write (or replace) the record `id` atomically; a no-op without a data folder.
    pub fn save(&self, kind: Kind, id: &str, parts: &[&[u8]]) -> Result<(), StoreError> {
        let Some(dir) = &self.dir else { return Ok(()) };
        let path = self.path(kind, id).ok_or_else(|| StoreError::BadId(id.to_string()))?;
        let folder = dir.join(kind.folder());
        let seq = self.temp_seq.fetch_add(1, Ordering::Relaxed);
        let temp = folder.join(format!("{id}.rec{TEMP}{}-{seq}", std::process::id()));
        let written = write_synced(&temp, &encode(parts)).and_then(|()| fs::rename(&temp, &path));
        if let Err(source) = written {
            let _ = fs::remove_file(&temp);
            return Err(StoreError::Write { path, source });
        }
        // The rename is durable once the folder's entry is.
        File::open(&folder)
            .and_then(|f| f.sync_all())
            .map_err(|source| StoreError::Sync { path: folder, source })
    }

    /// Delete the record `id`, if any; failures are logged.
    pub fn delete(&self, kind: Kind, id: &str) {
        let Some(path) = self.path(kind, id) else { return };
        match fs::remove_file(&path) {
            Ok(()) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => tracing::warn!(file = %path.display(), "cannot delete a record: {e}"),
        }
    }

    /// The ids of every file that looks like a record of `kind`, readable or not (new ids must
    /// not reuse one).
    pub fn ids(&self, kind: Kind) -> Vec<String> {
        let Some(dir) = &self.dir else { return Vec::new() };
        let Ok(entries) = fs::read_dir(dir.join(kind.folder())) else { return Vec::new() };
        let mut ids: Vec<String> = entries
            .flatten()
            .filter_map(|e| e.file_name().to_str()?.strip_suffix(".rec").map(str::to_string))
            .filter(|id| valid_id(id))
            .collect();
        ids.sort();
        ids
    }

    /// Every record of `kind` that reads back whole; any other is skipped with a warning.
    pub fn load(&self, kind: Kind) -> Vec<Record> {
        let mut out = Vec::new();
        for id in self.ids(kind) {
            let Some(path) = self.path(kind, &id) else { continue };
            match fs::read(&path).map_err(Unreadable::Read).and_then(|bytes| decode(&bytes)) {
                Ok(parts) => out.push(Record { id, parts }),
                Err(e) => {
                    tracing::warn!(file = %path.display(), "skipping a record that does not read back: {e}")
                }
            }
        }
        out
    }

    /// Log a record that read back whole but whose content is refused, and skip it.
    pub fn skip(&self, kind: Kind, id: &str, why: &dyn std::fmt::Display) {
        let file = self.path(kind, id).map(|p| p.display().to_string()).unwrap_or_default();
        tracing::warn!(%file, "skipping a record: {why}");
    }
}

/// Why a record could not be kept.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("data folder {}: {source}", path.display())]
    Folder { path: PathBuf, source: std::io::Error },
    #[error("{0:?} cannot name a record file")]
    BadId(String),
    #[error("cannot write {}: {source}", path.display())]
    Write { path: PathBuf, source: std::io::Error },
    #[error("cannot sync {}: {source}", path.display())]
    Sync { path: PathBuf, source: std::io::Error },
    #[error("cannot encode the record's header: {0}")]
    Header(#[from] serde_json::Error),
    #[error("the task writing the record failed: {0}")]
    Task(#[from] tokio::task::JoinError),
}

/// Why a file in the data folder is not a record.
#[derive(Debug, thiserror::Error)]
pub enum Unreadable {
    #[error("cannot read it: {0}")]
    Read(std::io::Error),
    #[error("{0} bytes: shorter than any record")]
    Short(usize),
    #[error("not a trirad record (no magic line)")]
    NoMagic,
    #[error("its digest does not match: truncated or damaged")]
    Digest,
    #[error("part {0} runs past the end")]
    PartPastEnd(usize),
    #[error("a length runs past the end")]
    LengthPastEnd,
    #[error("{0} bytes after the last part")]
    Trailing(usize),
}

/// Ids the service makes (`scene-3`, `r12-9f3a0c1b`): letters, digits, `-` and `_`, so an id
/// names a file in its folder and nothing else.
fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && id.len() <= 128
        && id.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
}

fn write_synced(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let mut f = File::create(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

/// The bytes of a record of `parts` (see the module's doc).
fn encode(parts: &[&[u8]]) -> Vec<u8> {
    let len = MAGIC.len() + 4 + parts.iter().map(|p| 8 + p.len()).sum::<usize>() + DIGEST;
    let mut out = Vec::with_capacity(len);
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&(parts.len() as u32).to_le_bytes());
    for p in parts {
        out.extend_from_slice(&(p.len() as u64).to_le_bytes());
        out.extend_from_slice(p);
    }
    let digest = Sha256::digest(&out);
    out.extend_from_slice(&digest);
    out
}

/// The parts of a record, or why it is not one: the digest is checked before any length is
/// read, so a damaged length can index nothing.
fn decode(bytes: &[u8]) -> Result<Vec<Vec<u8>>, Unreadable> {
    let body_len = bytes
        .len()
        .checked_sub(DIGEST)
        .filter(|&n| n >= MAGIC.len() + 4)
        .ok_or(Unreadable::Short(bytes.len()))?;
    let (body, digest) = bytes.split_at(body_len);
    if !body.starts_with(MAGIC) {
        return Err(Unreadable::NoMagic);
    }
    if Sha256::digest(body).as_slice() != digest {
        return Err(Unreadable::Digest);
    }
    let mut rest = &body[MAGIC.len()..];
    let count = u32::from_le_bytes(take::<4>(&mut rest)?) as usize;
    let mut parts = Vec::with_capacity(count.min(16));
    for i in 0..count {
        let len = u64::from_le_bytes(take::<8>(&mut rest)?);
        let len = usize::try_from(len).ok().filter(|&n| n <= rest.len());
        let len = len.ok_or(Unreadable::PartPastEnd(i))?;
        let (part, tail) = rest.split_at(len);
        parts.push(part.to_vec());
        rest = tail;
    }
    if !rest.is_empty() {
        return Err(Unreadable::Trailing(rest.len()));
    }
    Ok(parts)
}

fn take<const N: usize>(rest: &mut &[u8]) -> Result<[u8; N], Unreadable> {
    let (head, tail) = rest.split_first_chunk::<N>().ok_or(Unreadable::LengthPastEnd)?;
    *rest = tail;
    Ok(*head)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_record_reads_back_its_parts_and_any_cut_or_flipped_byte_is_refused() {
        let parts: [&[u8]; 3] = [b"{\"id\":1}", b"", &[7u8; 300]];
        let bytes = encode(&parts);
        assert_eq!(decode(&bytes).unwrap(), parts.iter().map(|p| p.to_vec()).collect::<Vec<_>>());
        for cut in 0..bytes.len() {
            assert!(decode(&bytes[..cut]).is_err(), "a record cut at {cut} bytes");
        }
        for at in 0..bytes.len() {
            let mut bad = bytes.clone();
            bad[at] ^= 0x10;
            assert!(decode(&bad).is_err(), "a flipped byte at {at}");
        }
    }

    #[test]
    fn ids_that_could_leave_the_folder_name_no_file() {
        for id in ["", "..", "a/b", "a.rec", "x\0", "scene 1"] {
            assert!(!valid_id(id), "{id:?}");
        }
        assert!(valid_id("scene-12") && valid_id("r3-0a1b2c3d"));
    }
}
