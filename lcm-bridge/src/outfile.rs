//! The output-file policy of the node and replay: an output is never a
//! file the same command reads (nor another of its outputs), compared by
//! file identity (device and inode, so symlinks and hard links count) and,
//! for files that do not exist yet, by resolved path; and an existing
//! output is replaced only when the run has produced its new content
//! (written to a temporary in the same directory, renamed on success,
//! removed otherwise). Devices (e.g. `/dev/full`, `/dev/null`) are written
//! in place.

use std::fs::{File, OpenOptions};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use impactobs_core::model::resolve_links as resolve;

/// Identity of a path: (device, inode) when it exists, else its resolved
/// absolute path (parent resolved, file name appended).
#[derive(Debug, PartialEq, Eq)]
enum Identity {
    Inode(u64, u64),
    Path(PathBuf),
}

fn identity(p: &Path) -> Identity {
    if let Ok(m) = std::fs::metadata(p) {
        return Identity::Inode(m.dev(), m.ino());
    }
    let parent = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let dir = std::fs::canonicalize(parent).unwrap_or_else(|_| parent.to_path_buf());
    Identity::Path(p.file_name().map(|n| dir.join(n)).unwrap_or(dir))
}

/// Refuses when an output (flag, path) is an input or another output.
pub fn check_distinct(inputs: &[(&str, &Path)], outputs: &[(&str, &Path)]) -> Result<(), String> {
    for (i, (oflag, o)) in outputs.iter().enumerate() {
        let id = identity(o);
        for (iflag, p) in inputs {
            if identity(p) == id {
                return Err(format!(
                    "{} {} is the same file as {} {}: this command reads it and never writes to its inputs; give another file",
                    oflag,
                    o.display(),
                    iflag,
                    p.display()
                ));
            }
        }
        for (flag2, o2) in &outputs[..i] {
            if identity(o2) == id {
                return Err(format!("{} {} and {} {} are the same file: give two different files", flag2, o2.display(), oflag, o.display()));
            }
        }
    }
    Ok(())
}

/// An output being written: a temporary beside `dest` until [`Pending::commit`]
/// (dropped without it, the temporary is removed and `dest` untouched).
pub struct Pending {
    dest: PathBuf,
    tmp: Option<PathBuf>,
}



impl Pending {
    /// Opens the file to write for `dest` (a symlink's target).
    pub fn create(dest: &Path) -> Result<(Pending, File), String> {
        let dest = &resolve(dest)?;
        let cannot = |e: std::io::Error| format!("cannot write {}: {}", dest.display(), e);
        if let Ok(m) = std::fs::metadata(dest) {
            if m.is_dir() {
                return Err(format!("cannot write {}: it is a directory", dest.display()));
            }
            if !m.is_file() {
                // A device or FIFO: written in place.
                let f = OpenOptions::new().write(true).open(dest).map_err(cannot)?;
                return Ok((Pending { dest: dest.to_path_buf(), tmp: None }, f));
            }
        }
        let name = dest.file_name().ok_or_else(|| format!("cannot write {}: not a file name", dest.display()))?;
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(name);
        tmp_name.push(format!(".tmp-{}", std::process::id()));
        let tmp = dest.with_file_name(tmp_name);
        let f = OpenOptions::new().write(true).create_new(true).open(&tmp).map_err(cannot)?;
        Ok((Pending { dest: dest.to_path_buf(), tmp: Some(tmp) }, f))
    }

    /// Puts the new content in place of `dest`.
    pub fn commit(mut self) -> Result<(), String> {
        if let Some(tmp) = self.tmp.take() {
            if let Err(e) = std::fs::rename(&tmp, &self.dest) {
                let _ = std::fs::remove_file(&tmp);
                return Err(format!("cannot write {}: {}", self.dest.display(), e));
            }
        }
        Ok(())
    }
}

impl Drop for Pending {
    fn drop(&mut self) {
        if let Some(tmp) = self.tmp.take() {
            let _ = std::fs::remove_file(tmp);
        }
    }
}

/// Writes `bytes` to `dest` through a [`Pending`] temporary.
pub fn write_whole(dest: &Path, bytes: &[u8]) -> Result<(), String> {
    use std::io::Write;
    let (p, mut f) = Pending::create(dest)?;
    f.write_all(bytes).and_then(|_| f.sync_all()).map_err(|e| format!("cannot write {}: {}", dest.display(), e))?;
    drop(f);
    p.commit()
}

/// Opens `path` for reading if it is a regular file (checked before it is
/// opened, since opening a FIFO blocks and a device may never end).
pub fn open_regular(path: &Path, what: &str) -> Result<File, String> {
    let meta = std::fs::metadata(path).map_err(|e| match e.kind() {
        std::io::ErrorKind::NotFound => format!("{}: no such {}", path.display(), what),
        _ => format!("cannot read {} {}: {}", what, path.display(), e),
    })?;
    if !meta.is_file() {
        let kind = if meta.is_dir() { "a directory" } else { "not a regular file (a device, FIFO or socket)" };
        return Err(format!("cannot read {} {}: it is {}; give the path of a regular file", what, path.display(), kind));
    }
    let f = File::open(path).map_err(|e| format!("cannot read {} {}: {}", what, path.display(), e))?;
    // The path may have been replaced between the two looks.
    if !f.metadata().map(|m| m.is_file()).unwrap_or(false) {
        return Err(format!("cannot read {} {}: not a regular file", what, path.display()));
    }
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    /// An output that is a symlink gets its target replaced (the link
    /// stays), an uncommitted one leaves the target and no temporary.
    #[test]
    fn a_link_output_replaces_its_target_only_on_commit() {
        let d = std::env::temp_dir().join(format!("impactobs-outfile-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        std::fs::write(d.join("target.lcmlog"), "old").unwrap();
        std::os::unix::fs::symlink("target.lcmlog", d.join("link.lcmlog")).unwrap();
        for commit in [false, true] {
            let (p, mut f) = Pending::create(&d.join("link.lcmlog")).unwrap();
            f.write_all(b"new").unwrap();
            drop(f);
            if commit {
                p.commit().unwrap();
            } else {
                drop(p);
            }
            let mut names: Vec<String> = std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
            names.sort();
            assert_eq!(names, ["link.lcmlog", "target.lcmlog"], "commit = {commit}");
            assert!(std::fs::symlink_metadata(d.join("link.lcmlog")).unwrap().file_type().is_symlink());
            assert_eq!(std::fs::read_to_string(d.join("target.lcmlog")).unwrap(), if commit { "new" } else { "old" });
        }
        std::fs::remove_dir_all(&d).unwrap();
    }
}
