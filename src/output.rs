//! Result files: atomic writes, so an interrupted or failed run never leaves a half-written
//! file or destroys results written earlier (write `.NAME.partial`, fsync, rename), and
//! atomic *sets* of files ([`OutputSet`]), so that a command's files in one directory are all
//! from the same run.
//!
//! # Output-set policy
//!
//! A command that writes several files (`simulate`, `run`, `process`, the sweeps, `merge`)
//! writes them into a staging directory beside the target, `PARENT/.NAME.staging`, and
//! publishes it at the end:
//!
//! * no target yet: the staging directory is renamed to the target;
//! * a target exists: its entries that are not the command's own (other commands' results,
//!   such as the sweeps' `latency/` and `outliers/` under `out/<scenario>/`, Slurm shard
//!   directories and logs, the user's files) are carried into the staging directory as hard
//!   links (directories recreated), without touching the target; then the target is renamed
//!   to `PARENT/.NAME.old`, the staging directory to the target, and the old one removed.
//!   The command's own files of the earlier run (its [`OutputSet`] family) are not carried
//!   over, so old and new results are never mixed.
//!
//! A kill before the final renames leaves the old target untouched (and a staging directory
//! beside it, removed by the next command writing there); a kill between the two renames
//! leaves `.NAME.old`, which the next command writing there renames back before it starts.
//! The target is therefore always the old set or the new one. One command at a time may write
//! to a given target. A sweep's staging directory is its resume state: a failed or
//! interrupted sweep keeps it, and the same command run again continues from it.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Failure writing a result file; carries the path.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {source}")]
pub struct OutputError {
    /// File or directory involved.
    pub path: PathBuf,
    /// Underlying I/O error.
    #[source]
    pub source: std::io::Error,
}

fn err(path: &Path) -> impl FnOnce(std::io::Error) -> OutputError + '_ {
    move |source| OutputError { path: path.to_path_buf(), source }
}

/// The temporary sibling used while `path` is being written; keeps the extension so that
/// writers choosing a format by extension (PNG) still work.
pub fn partial_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".partial.{name}"))
}

/// Create `dir` (and parents) or report why not.
pub fn ensure_dir(dir: &Path) -> Result<(), OutputError> {
    fs::create_dir_all(dir).map_err(err(dir))
}

/// Write `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let tmp = partial_path(path);
    {
        let mut f = fs::File::create(&tmp).map_err(err(&tmp))?;
        f.write_all(bytes).map_err(err(&tmp))?;
        f.sync_all().map_err(err(&tmp))?;
    }
    fs::rename(&tmp, path).map_err(err(path))
}

/// Run `produce` on the partial path, then rename it into place; on failure the partial
/// file is removed and any earlier `path` is left untouched.
pub fn produce_atomic<E>(
    path: &Path,
    produce: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<Result<(), E>, OutputError> {
    let tmp = partial_path(path);
    match produce(&tmp) {
        Ok(()) => fs::rename(&tmp, path).map_err(err(path)).map(Ok),
        Err(e) => {
            let _ = fs::remove_file(&tmp);
            Ok(Err(e))
        }
    }
}

/// The files a command owns in its output directory: exact names, or `*.EXT` for every name
/// ending in `.EXT`. Entries of an existing target matching none of them are carried over.
pub type Family = &'static [&'static str];

fn in_family(family: Family, name: &str) -> bool {
    family.iter().any(|p| match p.strip_prefix('*') {
        Some(suffix) => name.ends_with(suffix),
        None => *p == name,
    })
}

/// A set of result files published as a whole (see the module's output-set policy). Write
/// the files into [`OutputSet::dir`], then call [`OutputSet::commit`]; dropped without a
/// commit, a non-resumable set removes its staging directory.
#[derive(Debug)]
pub struct OutputSet {
    target: PathBuf,
    staging: PathBuf,
    backup: PathBuf,
    family: Family,
    resumable: bool,
    fresh: bool,
    done: bool,
}

impl OutputSet {
    /// Start a set for `target`, staged from scratch (a stale staging directory of a killed
    /// run is removed).
    pub fn begin(target: &Path, family: Family) -> Result<OutputSet, OutputError> {
        let set = Self::new(target, family, false)?;
        if set.staging.exists() {
            fs::remove_dir_all(&set.staging).map_err(err(&set.staging))?;
        }
        ensure_dir(&set.staging)?;
        Ok(set)
    }

    /// Start or resume the set of a resumable command (a sweep): an existing staging
    /// directory (a failed or killed run) is kept; otherwise it starts with hard links to the
    /// target's `seed` entries (the finished jobs of an earlier run), so work done is reused.
    pub fn resume(target: &Path, family: Family, seed: &[&str]) -> Result<OutputSet, OutputError> {
        let mut set = Self::new(target, family, true)?;
        if !set.staging.exists() {
            set.fresh = true;
            let tmp = set.staging.with_file_name(format!(
                "{}.seeding",
                set.staging.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default()
            ));
            if tmp.exists() {
                fs::remove_dir_all(&tmp).map_err(err(&tmp))?;
            }
            ensure_dir(&tmp)?;
            for name in seed {
                let src = set.target.join(name);
                if fs::symlink_metadata(&src).is_ok() {
                    link_tree(&src, &tmp.join(name))?;
                }
            }
            fs::rename(&tmp, &set.staging).map_err(err(&set.staging))?;
        }
        Ok(set)
    }

    fn new(target: &Path, family: Family, resumable: bool) -> Result<OutputSet, OutputError> {
        let refuse = |why: &str| OutputError {
            path: target.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, why.to_string()),
        };
        let name = match target.file_name() {
            Some(n)
                if target
                    .components()
                    .next_back()
                    .is_some_and(|c| matches!(c, std::path::Component::Normal(_))) =>
            {
                n.to_string_lossy().into_owned()
            }
            _ => return Err(refuse("an output directory must end in a directory name (not ., .. or /)")),
        };
        let parent = match target.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        ensure_dir(&parent)?;
        if let Ok(meta) = fs::metadata(target) {
            if !meta.is_dir() {
                return Err(refuse("exists and is not a directory"));
            }
            // Publishing renames the target: never the directory we (or the shell) stand in.
            if let (Ok(t), Ok(cwd)) = (target.canonicalize(), std::env::current_dir()) {
                if cwd.starts_with(&t) {
                    return Err(refuse("contains the current directory, which publishing would rename; choose another directory"));
                }
            }
        }
        let set = OutputSet {
            target: target.to_path_buf(),
            staging: parent.join(format!(".{name}.staging")),
            backup: parent.join(format!(".{name}.old")),
            family,
            resumable,
            fresh: false,
            done: false,
        };
        set.recover()?;
        Ok(set)
    }

    /// Finish a publication a kill interrupted: between the two renames the target is
    /// missing and `.NAME.old` holds the earlier set; after them only the removal was left.
    fn recover(&self) -> Result<(), OutputError> {
        if fs::symlink_metadata(&self.backup).is_err() {
            return Ok(());
        }
        if fs::symlink_metadata(&self.target).is_err() {
            eprintln!(
                "note: restoring {} from {} (a publication was interrupted)",
                self.target.display(),
                self.backup.display()
            );
            fs::rename(&self.backup, &self.target).map_err(err(&self.target))
        } else {
            fs::remove_dir_all(&self.backup).map_err(err(&self.backup))
        }
    }

    /// Whether a resumable set started now (seeded from the target) rather than from the
    /// staging directory of an earlier, unfinished run.
    pub fn fresh(&self) -> bool {
        self.fresh
    }

    /// Give up: remove the staging directory (the target is untouched).
    pub fn discard(mut self) -> Result<(), OutputError> {
        self.done = true;
        fs::remove_dir_all(&self.staging).map_err(err(&self.staging))
    }

    /// Where the files are written until [`OutputSet::commit`].
    pub fn dir(&self) -> &Path {
        &self.staging
    }

    /// The final directory.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// `path` inside the staging directory, as it will be named once published.
    pub fn published(&self, path: &Path) -> PathBuf {
        match path.strip_prefix(&self.staging) {
            Ok(rel) => self.target.join(rel),
            Err(_) => path.to_path_buf(),
        }
    }

    /// Publish: carry the target's foreign entries over, then swap the directories.
    pub fn commit(mut self) -> Result<(), OutputError> {
        if let Ok(entries) = fs::read_dir(&self.target) {
            for e in entries {
                let e = e.map_err(err(&self.target))?;
                let name = e.file_name().to_string_lossy().into_owned();
                let dst = self.staging.join(&name);
                if in_family(self.family, &name)
                    || name.starts_with(".partial.")
                    || fs::symlink_metadata(&dst).is_ok()
                {
                    continue;
                }
                link_tree(&e.path(), &dst)?;
            }
            fs::rename(&self.target, &self.backup).map_err(err(&self.target))?;
            fs::rename(&self.staging, &self.target).map_err(err(&self.target))?;
            fs::remove_dir_all(&self.backup).map_err(err(&self.backup))?;
        } else {
            fs::rename(&self.staging, &self.target).map_err(err(&self.target))?;
        }
        self.done = true;
        Ok(())
    }
}

impl Drop for OutputSet {
    fn drop(&mut self) {
        if !self.done && !self.resumable {
            let _ = fs::remove_dir_all(&self.staging);
        }
    }
}

/// Recreate `src` at `dst` with hard links to its files (copies where the file system has
/// none), directories recreated, symbolic links copied as links.
fn link_tree(src: &Path, dst: &Path) -> Result<(), OutputError> {
    let meta = fs::symlink_metadata(src).map_err(err(src))?;
    if meta.is_dir() {
        fs::create_dir(dst).map_err(err(dst))?;
        for e in fs::read_dir(src).map_err(err(src))? {
            let e = e.map_err(err(src))?;
            link_tree(&e.path(), &dst.join(e.file_name()))?;
        }
        return Ok(());
    }
    #[cfg(unix)]
    if meta.file_type().is_symlink() {
        let to = fs::read_link(src).map_err(err(src))?;
        return std::os::unix::fs::symlink(to, dst).map_err(err(dst));
    }
    if fs::hard_link(src, dst).is_err() {
        fs::copy(src, dst).map_err(err(dst))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_and_leaves_no_partial() {
        let dir = std::env::temp_dir().join(format!("dgnss-output-{}", std::process::id()));
        ensure_dir(&dir).unwrap();
        let p = dir.join("a.csv");
        write_atomic(&p, b"one").unwrap();
        write_atomic(&p, b"two").unwrap();
        assert_eq!(fs::read(&p).unwrap(), b"two");
        assert!(!partial_path(&p).exists());
        let failed: Result<Result<(), &str>, _> = produce_atomic(&p, |_| Err("boom"));
        assert!(failed.unwrap().is_err());
        assert_eq!(fs::read(&p).unwrap(), b"two", "earlier result survives a failed write");
        fs::remove_dir_all(&dir).unwrap();
    }

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("dgnss-set-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        ensure_dir(&d).unwrap();
        d
    }

    const FAMILY: Family = &["a.csv", "*.png"];

    #[test]
    fn set_replaces_own_files_keeps_foreign_and_leaves_nothing_beside() {
        let root = tmp("replace");
        let t = root.join("t");
        let set = OutputSet::begin(&t, FAMILY).unwrap();
        write_atomic(&set.dir().join("a.csv"), b"1").unwrap();
        write_atomic(&set.dir().join("old.png"), b"p").unwrap();
        assert!(!t.exists(), "nothing at the target before the commit");
        set.commit().unwrap();
        ensure_dir(&t.join("latency")).unwrap();
        write_atomic(&t.join("latency/x.csv"), b"kept").unwrap();
        write_atomic(&t.join("notes.txt"), b"mine").unwrap();
        let set = OutputSet::begin(&t, FAMILY).unwrap();
        write_atomic(&set.dir().join("a.csv"), b"2").unwrap();
        // Before the commit the old set is intact.
        assert_eq!(fs::read(t.join("a.csv")).unwrap(), b"1");
        set.commit().unwrap();
        assert_eq!(fs::read(t.join("a.csv")).unwrap(), b"2");
        assert!(!t.join("old.png").exists(), "a stale member of the old set is dropped");
        assert_eq!(fs::read(t.join("latency/x.csv")).unwrap(), b"kept");
        assert_eq!(fs::read(t.join("notes.txt")).unwrap(), b"mine");
        let mut beside: Vec<_> = fs::read_dir(&root).unwrap().map(|e| e.unwrap().file_name()).collect();
        beside.sort();
        assert_eq!(beside, vec![std::ffi::OsString::from("t")]);
        fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn failed_set_leaves_the_old_one_and_an_interrupted_swap_is_undone() {
        let root = tmp("fail");
        let t = root.join("t");
        let set = OutputSet::begin(&t, FAMILY).unwrap();
        write_atomic(&set.dir().join("a.csv"), b"1").unwrap();
        set.commit().unwrap();
        {
            let set = OutputSet::begin(&t, FAMILY).unwrap();
            write_atomic(&set.dir().join("a.csv"), b"2").unwrap();
            // Dropped without commit: the command failed.
        }
        assert_eq!(fs::read(t.join("a.csv")).unwrap(), b"1");
        assert!(!root.join(".t.staging").exists());
        // A kill between the two renames: the target is missing, the old set beside it.
        fs::rename(&t, root.join(".t.old")).unwrap();
        let set = OutputSet::begin(&t, FAMILY).unwrap();
        assert_eq!(fs::read(t.join("a.csv")).unwrap(), b"1", "restored before the new run");
        drop(set);
        assert!(OutputSet::begin(Path::new("."), FAMILY).is_err());
        assert!(OutputSet::begin(&t.join("a.csv"), FAMILY).is_err(), "a file is no directory");
        fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn resumable_set_keeps_its_staging_and_seeds_from_the_target() {
        let root = tmp("resume");
        let t = root.join("t");
        let set = OutputSet::resume(&t, FAMILY, &["a.csv"]).unwrap();
        write_atomic(&set.dir().join("a.csv"), b"1").unwrap();
        drop(set);
        let set = OutputSet::resume(&t, FAMILY, &["a.csv"]).unwrap();
        assert_eq!(fs::read(set.dir().join("a.csv")).unwrap(), b"1", "kept for the resume");
        set.commit().unwrap();
        let set = OutputSet::resume(&t, FAMILY, &["a.csv"]).unwrap();
        assert_eq!(fs::read(set.dir().join("a.csv")).unwrap(), b"1", "seeded from the target");
        set.commit().unwrap();
        fs::remove_dir_all(&root).unwrap();
    }

    #[test]
    fn unwritable_dir_is_an_error_with_path() {
        let e = write_atomic(Path::new("/proc/definitely/not/here.csv"), b"x").unwrap_err();
        assert!(e.to_string().contains("/proc/definitely/not"));
    }
}
