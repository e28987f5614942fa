//! Names that become file names: a garment's, a batch item's. One plain component of a path, so that
//! `OUT/NAME.obj` stays in `OUT` (a name `../../x` or `/etc/x` would write elsewhere) and lists,
//! terminals and job files show it as it is (no control characters).

/// Why a name cannot be a file name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} `{shown}` cannot name a file: {why}")]
pub struct BadName {
    pub what: &'static str,
    /// The name with control characters escaped.
    pub shown: String,
    pub why: &'static str,
}

/// Longest name accepted, in bytes: file systems allow 255 per component, and outputs add a
/// suffix (`.body.pc2`, `.done.json`) and the temporary prefix and process id.
pub const MAX_NAME_BYTES: usize = 160;

/// `name` as one plain file-name component, or why not (`what` names it in the error: "garment name").
pub fn check_file_name(what: &'static str, name: &str) -> Result<(), BadName> {
    let bad = |why| {
        Err(BadName {
            what,
            shown: name.escape_debug().to_string(),
            why,
        })
    };
    if name.is_empty() {
        return bad("it is empty");
    }
    if name.chars().any(char::is_control) {
        return bad("it has control characters");
    }
    if name.contains(['/', '\\']) {
        return bad("it has a path separator (give a plain name; the folder is the output's)");
    }
    if name == "." || name == ".." {
        return bad("it is a directory");
    }
    if name.starts_with('.') {
        return bad("it starts with `.` (hidden, and the prefix of drape's temporary files)");
    }
    if name.len() > MAX_NAME_BYTES {
        return bad("it is longer than 160 bytes");
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_names_pass_and_the_rest_say_why() {
        for ok in ["shorts", "Coat v2", "walk_t-shirt_s0", "été", &"x".repeat(160)] {
            assert_eq!(check_file_name("name", ok), Ok(()), "{ok}");
        }
        for (bad, why) in [
            ("", "empty"),
            ("../../x", "separator"),
            ("/etc/x", "separator"),
            ("a\\b", "separator"),
            ("..", "directory"),
            (".hidden", "starts with"),
            ("a\tb", "control"),
            ("a\nb", "control"),
            (&"x".repeat(161), "longer"),
        ] {
            let e = check_file_name("garment name", bad).unwrap_err().to_string();
            assert!(e.contains(why) && e.starts_with("garment name `"), "{bad:?}: {e}");
            assert!(!e.contains('\n') && !e.contains('\t'), "{e}");
        }
    }
}
