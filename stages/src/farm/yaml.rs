//! A small YAML writer for the job bundles: ordered maps (a template reads top-down: name, parameters,
//! steps), lists, scalars and literal blocks. Strings are written double-quoted with JSON's escapes,
//! which YAML 1.2 reads as the same string, so no value can turn into a number, a boolean or a comment.
//! Writing only, and only this: no YAML crate is a dependency for it.

use std::fmt::Write as _;

/// A YAML value.
#[derive(Clone, Debug, PartialEq)]
pub enum Yaml {
    Str(String),
    Int(i64),
    Bool(bool),
    List(Vec<Yaml>),
    /// Entries in the order written.
    Map(Vec<(String, Yaml)>),
    /// A literal block (`|`): text written as it is, line by line (scripts, descriptions).
    Block(String),
}

/// `[("key", value), ...]` → a map.
pub fn map<const N: usize>(entries: [(&str, Yaml); N]) -> Yaml {
    Yaml::Map(entries.into_iter().map(|(k, v)| (k.to_string(), v)).collect())
}

pub fn s(v: impl Into<String>) -> Yaml {
    Yaml::Str(v.into())
}

pub fn list<T: Into<String>>(v: impl IntoIterator<Item = T>) -> Yaml {
    Yaml::List(v.into_iter().map(|x| Yaml::Str(x.into())).collect())
}

impl Yaml {
    /// The document, ending in a newline.
    pub fn to_document(&self) -> String {
        let mut out = String::new();
        for line in self.lines(0) {
            out.push_str(&line);
            out.push('\n');
        }
        out
    }

    fn scalar(&self) -> Option<String> {
        match self {
            Yaml::Str(v) => Some(serde_json::to_string(v).expect("a string serialises")),
            Yaml::Int(v) => Some(v.to_string()),
            Yaml::Bool(v) => Some(v.to_string()),
            Yaml::List(v) if v.is_empty() => Some("[]".into()),
            Yaml::Map(v) if v.is_empty() => Some("{}".into()),
            _ => None,
        }
    }

    /// The lines of a map or list at `indent` spaces.
    fn lines(&self, indent: usize) -> Vec<String> {
        let pad = " ".repeat(indent);
        let mut out = Vec::new();
        match self {
            Yaml::Map(entries) => {
                for (k, v) in entries {
                    let key = if k.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') && !k.is_empty() {
                        k.clone()
                    } else {
                        serde_json::to_string(k).expect("a string serialises")
                    };
                    if let Some(sc) = v.scalar() {
                        out.push(format!("{pad}{key}: {sc}"));
                    } else if let Yaml::Block(text) = v {
                        out.push(format!("{pad}{key}: |"));
                        block(&mut out, text, indent + 2);
                    } else {
                        out.push(format!("{pad}{key}:"));
                        out.extend(v.lines(indent + 2));
                    }
                }
            }
            Yaml::List(items) => {
                for v in items {
                    if let Some(sc) = v.scalar() {
                        out.push(format!("{pad}- {sc}"));
                    } else if let Yaml::Block(text) = v {
                        out.push(format!("{pad}- |"));
                        block(&mut out, text, indent + 2);
                    } else {
                        // The item's first line moves up beside the dash.
                        let mut inner = v.lines(indent + 2);
                        inner[0] = format!("{pad}- {}", inner[0].trim_start());
                        out.extend(inner);
                    }
                }
            }
            other => out.push(format!("{pad}{}", other.scalar().unwrap_or_default())),
        }
        out
    }
}

fn block(out: &mut Vec<String>, text: &str, indent: usize) {
    let pad = " ".repeat(indent);
    for line in text.lines() {
        let mut l = String::new();
        if !line.is_empty() {
            let _ = write!(l, "{pad}{line}");
        }
        out.push(l);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn maps_lists_and_blocks_indent_as_yaml_reads_them() {
        let doc = map([
            ("name", s("a: b")),
            ("n", Yaml::Int(3)),
            (
                "steps",
                Yaml::List(vec![
                    map([("name", s("Drape")), ("args", list(["x", "--y"]))]),
                    map([("empty", Yaml::List(vec![]))]),
                ]),
            ),
            ("script", Yaml::Block("echo 1\n\necho 2\n".into())),
            ("odd key", Yaml::Bool(true)),
        ]);
        let want = r#"name: "a: b"
n: 3
steps:
  - name: "Drape"
    args:
      - "x"
      - "--y"
  - empty: []
script: |
  echo 1

  echo 2
"odd key": true
"#;
        assert_eq!(doc.to_document(), want);
    }

    #[test]
    fn strings_are_quoted_so_nothing_changes_type() {
        let doc = map([("v", list(["yes", "0..8", "# no comment", "line\nbreak", "{{Param.X}}"]))]);
        let t = doc.to_document();
        for want in [
            r#""yes""#,
            r#""0..8""#,
            r##""# no comment""##,
            r#""line\nbreak""#,
            r#""{{Param.X}}""#,
        ] {
            assert!(t.contains(want), "{t}");
        }
    }
}
