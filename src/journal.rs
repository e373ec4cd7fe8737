//! An append-only journal of finished work, one line per item, written as each item finishes
//! so that a run killed at any moment (`kill -9` included) resumes where it stopped: the
//! experiments' grids and the Monte-Carlo campaigns share it.
//!
//! A line counts only once its newline is on disk; a partial last line (the process died in
//! the middle of a write) is cut off when the journal is reopened, and its item runs again.

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result};

/// An open journal; [`Journal::append`] may be called from several threads.
pub struct Journal {
    path: PathBuf,
    file: Mutex<File>,
}

impl Journal {
    /// Open the journal at `path` for appending. With `resume`, return the complete lines
    /// already in it (without their newlines) after cutting off a partial last line; without,
    /// start it empty.
    ///
    /// # Errors
    /// If the file cannot be opened, read or truncated.
    pub fn open(path: &Path, resume: bool) -> Result<(Journal, Vec<String>)> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        }
        let mut lines = Vec::new();
        if !resume && path.exists() {
            fs::remove_file(path).with_context(|| format!("cannot remove {}", path.display()))?;
        }
        let mut file = OpenOptions::new()
            .create(true)
            .read(true)
            .append(true)
            .open(path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        if resume {
            let mut bytes = Vec::new();
            file.read_to_end(&mut bytes).with_context(|| format!("cannot read {}", path.display()))?;
            let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |k| k + 1);
            if complete < bytes.len() {
                // The process died mid-write: drop the fragment so the next line starts clean.
                file.set_len(complete as u64).with_context(|| format!("cannot truncate {}", path.display()))?;
                file.seek(SeekFrom::End(0))?;
            }
            let text = String::from_utf8_lossy(&bytes[..complete]);
            lines = text.lines().map(str::to_string).collect();
        }
        Ok((Journal { path: path.to_path_buf(), file: Mutex::new(file) }, lines))
    }

    /// Append one line (a newline is added) in a single write, so lines from several threads
    /// never interleave; the write goes straight to the file (no user-space buffer to flush).
    ///
    /// # Errors
    /// If the write fails.
    pub fn append(&self, line: &str) -> Result<()> {
        let mut bytes = Vec::with_capacity(line.len() + 1);
        bytes.extend_from_slice(line.as_bytes());
        bytes.push(b'\n');
        let mut file = self.file.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        file.write_all(&bytes).with_context(|| format!("cannot append to {}", self.path.display()))?;
        file.flush()?;
        Ok(())
    }

    /// Where the journal is.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_partial_last_line_is_cut_off_on_resume_and_complete_lines_are_kept() {
        let dir = std::env::temp_dir().join(format!("parcel-lift-journal-{}", std::process::id()));
        let path = dir.join("j.txt");
        let (j, old) = Journal::open(&path, false).unwrap();
        assert!(old.is_empty());
        j.append("one").unwrap();
        j.append("two").unwrap();
        drop(j);
        // A write cut short by a kill: no newline.
        OpenOptions::new().append(true).open(&path).unwrap().write_all(b"thr").unwrap();
        let (j, old) = Journal::open(&path, true).unwrap();
        assert_eq!(old, ["one", "two"]);
        j.append("three").unwrap();
        drop(j);
        assert_eq!(fs::read_to_string(&path).unwrap(), "one\ntwo\nthree\n");
        // Without resume the journal starts empty.
        let (_, old) = Journal::open(&path, false).unwrap();
        assert!(old.is_empty());
        assert_eq!(fs::read_to_string(&path).unwrap(), "");
        fs::remove_dir_all(&dir).unwrap();
    }
}
