//! What a command writes, parsed once from the output's extension (case-insensitive): every command
//! that writes frames (`run`, `batch`, `simulate`, `body pose`, the farm) takes its outputs as
//! [`Output`]s, so an unknown extension is refused where the path is given, before any work, and the
//! sinks match on the kind instead of comparing extension strings.

use std::fmt;
use std::path::{Path, PathBuf};

use drape_formats::cache::UsdEncoding;
use serde::{Deserialize, Serialize};

/// A kind of output file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum OutputKind {
    /// USD crate (binary) layer.
    Usdc,
    /// USD text layer.
    Usda,
    /// `.usd`: written as a crate file (what usd-core writes for the extension).
    Usd,
    /// glTF binary: the garment as morph targets, the body skinned.
    Glb,
    /// Point Cache 2: one mesh per file (the body beside as `NAME.body.pc2`).
    Pc2,
    /// A folder `NAME/` of per-frame `NAME.NNNN.obj`.
    Obj,
    /// A preview contact sheet (not an animation cache).
    Png,
}

impl OutputKind {
    pub const ALL: [OutputKind; 7] = [
        OutputKind::Usdc,
        OutputKind::Usda,
        OutputKind::Usd,
        OutputKind::Glb,
        OutputKind::Pc2,
        OutputKind::Obj,
        OutputKind::Png,
    ];

    /// The extension, lower case, without the dot.
    pub fn ext(self) -> &'static str {
        match self {
            OutputKind::Usdc => "usdc",
            OutputKind::Usda => "usda",
            OutputKind::Usd => "usd",
            OutputKind::Glb => "glb",
            OutputKind::Pc2 => "pc2",
            OutputKind::Obj => "obj",
            OutputKind::Png => "png",
        }
    }

    /// A format's name as a job file gives it (`usdc`, `.PC2`).
    pub fn parse(name: &str) -> Option<OutputKind> {
        let name = name.trim().trim_start_matches('.');
        OutputKind::ALL.into_iter().find(|k| k.ext().eq_ignore_ascii_case(name))
    }

    /// The kind a path's extension names.
    pub fn of(path: &Path) -> Option<OutputKind> {
        OutputKind::parse(path.extension()?.to_str()?)
    }

    /// An animation cache (every kind but the preview sheet).
    pub fn is_cache(self) -> bool {
        self != OutputKind::Png
    }

    pub fn usd_encoding(self) -> Option<UsdEncoding> {
        match self {
            OutputKind::Usda => Some(UsdEncoding::Usda),
            OutputKind::Usdc | OutputKind::Usd => Some(UsdEncoding::Usdc),
            _ => None,
        }
    }

    /// `kinds` as a message lists them: `.usdc, .usda, .usd, .glb, .pc2, .obj or .png`.
    pub fn list(kinds: &[OutputKind]) -> String {
        let names: Vec<String> = kinds.iter().map(|k| format!(".{}", k.ext())).collect();
        match names.split_last() {
            None => String::new(),
            Some((last, [])) => last.clone(),
            Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
        }
    }

    /// The animation caches (every kind but the preview).
    pub fn caches() -> Vec<OutputKind> {
        OutputKind::ALL.into_iter().filter(|k| k.is_cache()).collect()
    }
}

impl fmt::Display for OutputKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.ext())
    }
}

/// An output file and its kind; serialised as the path (so a sequence's spec and the batch
/// fingerprint read as paths), parsed back with its kind.
#[derive(Clone, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(try_from = "PathBuf", into = "PathBuf")]
pub struct Output {
    path: PathBuf,
    kind: OutputKind,
}

/// Why a path cannot be an output.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct UnknownOutput {
    pub path: PathBuf,
    /// A kind the extension names that the command does not write.
    pub found: Option<OutputKind>,
    pub expected: String,
}

impl UnknownOutput {
    /// The message without the path, for errors that name the path themselves.
    pub fn reason(&self) -> String {
        match self.found {
            Some(k) => format!("this command writes no .{k} (expected {})", self.expected),
            None => format!("unknown extension (expected {})", self.expected),
        }
    }
}

impl fmt::Display for UnknownOutput {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "output {}: {}", self.path.display(), self.reason())
    }
}

impl std::error::Error for UnknownOutput {}

impl Output {
    /// The output at `path`, of the kind its extension names.
    pub fn new(path: impl Into<PathBuf>) -> Result<Output, UnknownOutput> {
        Output::among(path, &OutputKind::ALL)
    }

    /// The output at `path` if its kind is one of `allowed` (a command that writes only some).
    pub fn among(path: impl Into<PathBuf>, allowed: &[OutputKind]) -> Result<Output, UnknownOutput> {
        let path = path.into();
        match OutputKind::of(&path) {
            Some(kind) if allowed.contains(&kind) => Ok(Output { path, kind }),
            found => Err(UnknownOutput {
                path,
                found,
                expected: OutputKind::list(allowed),
            }),
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn kind(&self) -> OutputKind {
        self.kind
    }

    /// The same output under another path (a sample's `NAME_s1.EXT`, a farm chunk's piece), which
    /// keeps the kind.
    pub fn with_path(&self, path: PathBuf) -> Output {
        Output { path, kind: self.kind }
    }

    /// Every file or folder the output writes: itself (an OBJ output: its folder of frames), and with
    /// the body a PC2's `NAME.body.pc2`.
    pub fn written_paths(&self, with_body: bool) -> Vec<PathBuf> {
        match self.kind {
            OutputKind::Obj => vec![drape_formats::cache::obj_folder(&self.path)],
            OutputKind::Pc2 if with_body => vec![self.path.clone(), crate::sinks::cache::body_cache_path(&self.path)],
            _ => vec![self.path.clone()],
        }
    }

    /// Where the output's files start (an OBJ output: its folder), as a manifest lists them.
    pub fn written_root(&self) -> PathBuf {
        match self.kind {
            OutputKind::Obj => drape_formats::cache::obj_folder(&self.path),
            _ => self.path.clone(),
        }
    }
}

impl TryFrom<PathBuf> for Output {
    type Error = UnknownOutput;
    fn try_from(p: PathBuf) -> Result<Output, UnknownOutput> {
        Output::new(p)
    }
}

impl From<Output> for PathBuf {
    fn from(o: Output) -> PathBuf {
        o.path
    }
}

impl AsRef<Path> for Output {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

impl std::ops::Deref for Output {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_come_from_extensions_in_any_case() {
        for k in OutputKind::ALL {
            assert_eq!(
                OutputKind::of(Path::new(&format!("a/b.{}", k.ext().to_uppercase()))),
                Some(k)
            );
            assert_eq!(OutputKind::parse(&format!(".{k}")), Some(k));
        }
        assert_eq!(OutputKind::of(Path::new("a/b.abc")), None);
        assert_eq!(OutputKind::of(Path::new("a/usdc")), None, "a name is not an extension");
        let e = Output::new("/tmp/x.abc").unwrap_err().to_string();
        assert!(
            e.contains("/tmp/x.abc") && e.contains(".usdc") && e.contains("or .png"),
            "{e}"
        );
        let e = Output::among("x.png", &OutputKind::caches()).unwrap_err().to_string();
        assert!(e.contains("writes no .png") && e.contains("or .obj)"), "{e}");
    }

    #[test]
    fn an_output_serialises_as_its_path_and_reads_back_with_its_kind() {
        let o = Output::new("d/shot.PC2").unwrap();
        let j = serde_json::to_string(&o).unwrap();
        assert_eq!(j, "\"d/shot.PC2\"");
        let back: Output = serde_json::from_str(&j).unwrap();
        assert_eq!((back.kind(), back.path()), (OutputKind::Pc2, Path::new("d/shot.PC2")));
        assert!(serde_json::from_str::<Output>("\"d/shot.abc\"").is_err());
        assert_eq!(
            o.written_paths(true),
            [PathBuf::from("d/shot.PC2"), PathBuf::from("d/shot.body.pc2")]
        );
        assert_eq!(
            Output::new("d/s.obj").unwrap().written_paths(false),
            [PathBuf::from("d/s")]
        );
    }
}

/// Why an output cannot be written where it is named: found before any work, since the writers
/// replace what is there only when they finish.
#[derive(Debug, thiserror::Error)]
pub enum OutputPlaceError {
    /// `--motion walk.glb --out walk.glb`: the input would be replaced by the result.
    #[error("output {}: it would overwrite the input {}", output.display(), input.display())]
    OverwritesInput { output: PathBuf, input: PathBuf },
    /// An OBJ sequence's folder holds something not of its own frames (the user's files, the
    /// garment being draped): it is replaced whole when the sequence is complete.
    #[error(
        "output {}: its folder {} holds {}, which is not one of its frames; an OBJ sequence replaces its folder whole (name another output)",
        output.display(), folder.display(), entry.display()
    )]
    ForeignFolder {
        output: PathBuf,
        folder: PathBuf,
        entry: PathBuf,
    },
}

impl Output {
    /// Refuses an output that would overwrite one of `inputs` (compared as canonical paths, so a
    /// symlink or `./` does not hide it) or an OBJ folder that holds anything but its own frames.
    pub fn check_place(&self, with_body: bool, inputs: &[&Path]) -> Result<(), OutputPlaceError> {
        let inputs: Vec<(PathBuf, &Path)> = inputs
            .iter()
            .filter_map(|p| std::fs::canonicalize(p).ok().map(|c| (c, *p)))
            .collect();
        for written in self.written_paths(with_body) {
            let Ok(w) = std::fs::canonicalize(&written) else {
                continue; // not there yet: it is no input
            };
            let folder = self.kind == OutputKind::Obj;
            if let Some((_, input)) = inputs.iter().find(|(c, _)| *c == w || (folder && c.starts_with(&w))) {
                return Err(OutputPlaceError::OverwritesInput {
                    output: self.path.clone(),
                    input: input.to_path_buf(),
                });
            }
        }
        if self.kind == OutputKind::Obj
            && let Some(entry) = drape_formats::cache::foreign_entry(&self.path)
        {
            return Err(OutputPlaceError::ForeignFolder {
                output: self.path.clone(),
                folder: drape_formats::cache::obj_folder(&self.path),
                entry,
            });
        }
        Ok(())
    }
}
