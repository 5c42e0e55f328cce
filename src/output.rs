//! The CLI's output-file policy, one for every file a command writes:
//!
//! - an output that is also an input of the same command (the same
//!   (device, inode), whatever the path spelling or links) is refused, as
//!   are two outputs naming one file, or an output that is a directory;
//! - every regular-file output is written to a temporary beside its target
//!   (same file system: the final rename is atomic) and renamed into place
//!   only by [`Staged::commit`], after the whole run has succeeded; a run
//!   that fails, or is stopped by SIGINT/SIGTERM ([`interrupted`]), removes
//!   its temporaries and leaves existing files untouched;
//! - a symlink is followed, so the temporary goes beside the file it names
//!   (and that file is replaced, not the link); a device or FIFO
//!   (`/dev/null`) is written directly, and gets no side files.

use std::os::unix::fs::MetadataExt as _;
use std::path::{Path, PathBuf};
use impactobs_core::model::resolve_links as resolve;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::{Arc, OnceLock};


/// One output: where the command writes, and where it lands on commit.
struct StagedFile {
    /// The temporary written to; None for a device or FIFO (written directly).
    tmp: Option<PathBuf>,
    /// The path as given (for [`Staged::write_path`]).
    given: PathBuf,
    /// The resolved target.
    target: PathBuf,
    /// Not produced after all ([`Staged::discard`]).
    discarded: bool,
}

/// The outputs of one command run (module docs).
pub struct Staged {
    /// (dev, inode) and flag of every input.
    inputs: Vec<((u64, u64), String)>,
    files: Vec<StagedFile>,
    committed: bool,
}

/// (dev, inode) of an existing file.
fn identity(path: &Path) -> Option<(u64, u64)> {
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}


/// `.NAME.tmp-PID.EXT` beside `path`: hidden, unique per process, and with
/// the target's extension (the figure writer picks its format by it).
fn temp_beside(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let ext = path.extension().map(|e| format!(".{}", e.to_string_lossy())).unwrap_or_default();
    path.with_file_name(format!(".{}.tmp-{}{}", name, std::process::id(), ext))
}

impl Staged {
    /// A run whose inputs are `inputs` (flag, path); inputs that do not
    /// exist are skipped (reading them fails on its own).
    pub fn new(inputs: &[(&str, &Path)]) -> Staged {
        let inputs = inputs.iter().filter_map(|(flag, p)| identity(p).map(|id| (id, flag.to_string()))).collect();
        Staged { inputs, files: Vec::new(), committed: false }
    }

    /// Registers output `path` (given with `flag`) and returns the path to
    /// write it to: a temporary, or the device itself. Refusals as in the
    /// module docs; the parent directory is created if missing.
    pub fn add(&mut self, flag: &str, path: &Path) -> Result<PathBuf, String> {
        let target = resolve(path)?;
        let shown = if target == path { path.display().to_string() } else { format!("{} (-> {})", path.display(), target.display()) };
        let direct = match std::fs::metadata(&target) {
            Ok(m) if m.is_dir() => return Err(format!("{} {} is a directory; name a file (in it or elsewhere)", flag, shown)),
            Ok(m) => {
                if let Some((_, input)) = self.inputs.iter().find(|(id, _)| *id == (m.dev(), m.ino())) {
                    return Err(format!("{} {} is the file given as {}: refusing to overwrite an input of this command", flag, shown, input));
                }
                !m.is_file()
            }
            Err(_) => false,
        };
        // Two outputs onto one file (existing or not).
        let key = |p: &Path| {
            let dir = p.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
            std::fs::canonicalize(dir).map(|d| d.join(p.file_name().unwrap_or_default())).unwrap_or_else(|_| p.to_path_buf())
        };
        if !direct && self.files.iter().any(|f| !f.discarded && key(&f.target) == key(&target)) {
            return Err(format!("{} {} is also another output of this command", flag, shown));
        }
        if let Some(dir) = target.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| match dir.ancestors().find(|d| d.exists()) {
                Some(f) if !f.is_dir() => format!("{} {}: {} is a file, not a directory", flag, shown, f.display()),
                _ => format!("{} {}: cannot create the directory {}: {}", flag, shown, dir.display(), e),
            })?;
        }
        let tmp = if direct { None } else { Some(temp_beside(&target)) };
        let write_to = tmp.clone().unwrap_or_else(|| target.clone());
        self.files.push(StagedFile { tmp, given: path.to_path_buf(), target, discarded: false });
        Ok(write_to)
    }

    /// Whether the output registered as number `index` (0-based) is written
    /// directly (a device or FIFO): such outputs get no side files.
    pub fn is_direct(&self, index: usize) -> bool {
        self.files.get(index).is_some_and(|f| f.tmp.is_none())
    }

    /// The resolved target of output `index`.
    pub fn target(&self, index: usize) -> &Path {
        &self.files[index].target
    }

    /// Where to write the output registered as `given` (the path passed to
    /// [`Staged::add`]).
    pub fn write_path(&self, given: &Path) -> Result<PathBuf, String> {
        self.files
            .iter()
            .find(|f| f.given == given && !f.discarded)
            .map(|f| f.tmp.clone().unwrap_or_else(|| f.target.clone()))
            .ok_or_else(|| format!("internal: the output {} was not registered", given.display()))
    }

    /// [`Staged::discard`] of the output registered as `given`.
    pub fn discard_path(&mut self, given: &Path) {
        if let Some(i) = self.files.iter().position(|f| f.given == given) {
            self.discard(i);
        }
    }

    /// Output `index` is not produced by this run after all (e.g. a figure
    /// with nothing to show): its temporary, if any, is removed now and
    /// [`Staged::commit`] leaves its target alone.
    pub fn discard(&mut self, index: usize) {
        if let Some(f) = self.files.get_mut(index) {
            if let Some(tmp) = f.tmp.take() {
                let _ = std::fs::remove_file(tmp);
            }
            f.discarded = true;
        }
    }

    /// Renames every temporary into place (unless a signal arrived first).
    pub fn commit(mut self) -> Result<(), String> {
        if let Some(sig) = interrupted() {
            return Err(interrupted_message(sig));
        }
        for f in self.files.iter().filter(|f| !f.discarded) {
            if let Some(tmp) = &f.tmp {
                std::fs::rename(tmp, &f.target).map_err(|e| format!("cannot write {}: {}", f.target.display(), e))?;
            }
        }
        self.committed = true;
        Ok(())
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        if !self.committed {
            for tmp in self.files.iter().filter_map(|f| f.tmp.as_ref()) {
                let _ = std::fs::remove_file(tmp);
            }
        }
    }
}

static SIGNAL: OnceLock<(Arc<AtomicBool>, Arc<AtomicI32>)> = OnceLock::new();

/// From now on SIGINT and SIGTERM set a flag ([`interrupted`]) instead of
/// killing the process, so that a run stops at its next check and removes
/// its temporaries; a second signal of the same kind kills at once (for a
/// run stuck where it does not check).
pub fn watch_signals() {
    SIGNAL.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        let which = Arc::new(AtomicI32::new(0));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            // Order matters: the shutdown hook sees the flag of an earlier signal.
            let _ = signal_hook::flag::register_conditional_shutdown(sig, 130, Arc::clone(&flag));
            let _ = signal_hook::flag::register(sig, Arc::clone(&flag));
            let w = Arc::clone(&which);
            // SAFETY: the handler only stores to an atomic (async-signal-safe).
            let _ = unsafe { signal_hook::low_level::register(sig, move || w.store(sig, Ordering::Relaxed)) };
        }
        (flag, which)
    });
}

/// The name of the signal that asked the run to stop, if any.
pub fn interrupted() -> Option<&'static str> {
    let (flag, which) = SIGNAL.get()?;
    if !flag.load(Ordering::Relaxed) {
        return None;
    }
    Some(if which.load(Ordering::Relaxed) == signal_hook::consts::SIGTERM { "SIGTERM" } else { "SIGINT" })
}

/// The error a run returns when stopped by `sig`.
pub fn interrupted_message(sig: &str) -> String {
    format!("interrupted by {}: nothing was written (temporary files removed)", sig)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_uncommitted_run_removes_every_temporary_and_a_committed_one_renames_them() {
        let d = std::env::temp_dir().join(format!("impactobs-staged-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        let input = d.join("in.toml");
        std::fs::write(&input, "x").unwrap();
        for commit in [false, true] {
            let mut s = Staged::new(&[("--model", &input)]);
            let a = s.add("--out", &d.join("a.npy")).unwrap();
            let b = s.add("--out (columns)", &d.join("a.npy.columns")).unwrap();
            std::fs::write(&a, "1").unwrap();
            // The second temporary exists when its write fails (full disk).
            std::fs::write(&b, "").unwrap();
            assert!(s.add("--plot", &d.join("a.npy")).is_err(), "two outputs onto one file");
            assert!(s.add("--plot", &input).is_err(), "an output onto an input");
            if commit {
                s.commit().unwrap();
            } else {
                drop(s);
            }
            let mut names: Vec<String> = std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
            names.sort();
            let expect: &[&str] = if commit { &["a.npy", "a.npy.columns", "in.toml"] } else { &["in.toml"] };
            assert_eq!(names, expect, "commit = {commit}");
        }
        std::fs::remove_dir_all(&d).unwrap();
    }
}
