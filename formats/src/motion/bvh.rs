//! BVH (Biovision hierarchy) motion: reader and writer.
//!
//! Reader: any rotation channel order (a joint's rotation is the product of its rotation channels in
//! the order listed, the usual BVH reading), position channels on any joint (they replace that joint's
//! offset for the frame), `End Site` tips, CMU and Mixamo names. Units: BVH has none; metres are
//! assumed unless the rest skeleton is implausibly tall for metres, then centimetres (Mixamo, most
//! exporters), or [`BvhOptions::scale`] says. Y up, as BVH files conventionally are.
//! Writer: ZXY rotation channels on every joint, XYZ position on the root and on joints whose
//! translation is animated.

use std::fmt::Write as _;
use std::path::Path;

use glam::{EulerRot, Quat, Vec3};

use super::{At, Motion, MotionError, Skeleton, SkeletonKind};

/// Options for [`read`].
#[derive(Clone, Debug, Default)]
pub struct BvhOptions {
    /// File units to metres; `None` guesses from the rest skeleton's height (metres if under 3 units,
    /// centimetres if under 300, else inches scaled... see [`guess_scale`]).
    pub scale: Option<f32>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Channel {
    Pos(usize),
    Rot(usize),
}

struct Tokens<'a> {
    words: Vec<(usize, &'a str)>,
    i: usize,
    path: &'a Path,
}

impl<'a> Tokens<'a> {
    fn new(path: &'a Path, text: &'a str) -> Self {
        let words = text
            .lines()
            .enumerate()
            .flat_map(|(l, line)| line.split_whitespace().map(move |w| (l + 1, w)))
            .collect();
        Tokens { words, i: 0, path }
    }

    /// The line of the token read last (the one an error is about), or of the first one.
    fn line(&self) -> usize {
        self.words.get(self.i.saturating_sub(1)).map_or(0, |w| w.0)
    }

    /// The line of the next token and how many tokens that line holds from here.
    fn next_row(&self) -> Option<(usize, usize)> {
        let line = self.words.get(self.i)?.0;
        Some((line, self.words[self.i..].iter().take_while(|w| w.0 == line).count()))
    }

    fn err(&self, field: &str, msg: impl Into<String>) -> MotionError {
        MotionError::invalid(
            self.path,
            At {
                line: Some(self.line()),
                frame: None,
            },
            field,
            msg,
        )
    }

    fn next(&mut self, field: &str) -> Result<&'a str, MotionError> {
        let w = self
            .words
            .get(self.i)
            .ok_or_else(|| self.err(field, "unexpected end of file (truncated?)"))?;
        self.i += 1;
        Ok(w.1)
    }

    fn peek(&self) -> Option<&'a str> {
        self.words.get(self.i).map(|w| w.1)
    }

    fn expect(&mut self, want: &str) -> Result<(), MotionError> {
        let w = self.next(want)?;
        if w.eq_ignore_ascii_case(want) {
            Ok(())
        } else {
            Err(self.err(want, format!("expected `{want}`, found `{w}`")))
        }
    }

    fn float(&mut self, field: &str) -> Result<f32, MotionError> {
        let w = self.next(field)?;
        let v: f32 = w
            .parse()
            .map_err(|_| self.err(field, format!("`{w}` is not a number")))?;
        if !v.is_finite() {
            return Err(self.err(field, format!("`{w}` is not finite")));
        }
        Ok(v)
    }
}

struct Parsed {
    names: Vec<String>,
    parents: Vec<Option<usize>>,
    offsets: Vec<Vec3>,
    ends: Vec<Option<Vec3>>,
    /// [J] channel lists.
    channels: Vec<Vec<Channel>>,
}

fn parse_hierarchy(t: &mut Tokens<'_>) -> Result<Parsed, MotionError> {
    t.expect("HIERARCHY")?;
    let mut p = Parsed {
        names: vec![],
        parents: vec![],
        offsets: vec![],
        ends: vec![],
        channels: vec![],
    };
    let kw = t.next("ROOT")?;
    if !kw.eq_ignore_ascii_case("ROOT") {
        return Err(t.err("ROOT", format!("expected `ROOT`, found `{kw}`")));
    }
    parse_joint(t, &mut p, None)?;
    Ok(p)
}

fn parse_joint(t: &mut Tokens<'_>, p: &mut Parsed, parent: Option<usize>) -> Result<(), MotionError> {
    // Iterative over siblings, recursive over children; depth is bounded by the file's nesting.
    if p.names.len() > 10_000 {
        return Err(t.err("JOINT", "more than 10000 joints"));
    }
    let name = t.next("joint name")?.to_string();
    if name == "{" {
        return Err(t.err("joint name", "missing joint name"));
    }
    let me = p.names.len();
    p.names.push(name.clone());
    p.parents.push(parent);
    p.offsets.push(Vec3::ZERO);
    p.ends.push(None);
    p.channels.push(vec![]);
    t.expect("{")?;
    loop {
        let w = t.next("joint body")?;
        match w.to_ascii_uppercase().as_str() {
            "OFFSET" => p.offsets[me] = Vec3::new(t.float("OFFSET")?, t.float("OFFSET")?, t.float("OFFSET")?),
            "CHANNELS" => {
                let n: usize = t
                    .next("CHANNELS")?
                    .parse()
                    .map_err(|_| t.err("CHANNELS", "channel count is not a number"))?;
                if n > 6 {
                    return Err(t.err(
                        "CHANNELS",
                        format!("joint `{name}` has {n} channels, at most 6 are meaningful"),
                    ));
                }
                for _ in 0..n {
                    let c = t.next("CHANNELS")?;
                    let ch = match c.to_ascii_lowercase().as_str() {
                        "xposition" => Channel::Pos(0),
                        "yposition" => Channel::Pos(1),
                        "zposition" => Channel::Pos(2),
                        "xrotation" => Channel::Rot(0),
                        "yrotation" => Channel::Rot(1),
                        "zrotation" => Channel::Rot(2),
                        _ => return Err(t.err("CHANNELS", format!("unknown channel `{c}` on joint `{name}`"))),
                    };
                    p.channels[me].push(ch);
                }
            }
            "JOINT" => parse_joint(t, p, Some(me))?,
            "END" => {
                t.expect("Site")?;
                t.expect("{")?;
                t.expect("OFFSET")?;
                p.ends[me] = Some(Vec3::new(
                    t.float("End Site")?,
                    t.float("End Site")?,
                    t.float("End Site")?,
                ));
                t.expect("}")?;
            }
            "}" => return Ok(()),
            _ => return Err(t.err("HIERARCHY", format!("unexpected `{w}` in joint `{name}`"))),
        }
    }
}

/// Guess file units → metres from the rest skeleton's vertical extent (joint heights and tips).
pub fn guess_scale(s: &Skeleton) -> f32 {
    let mut lo = f32::INFINITY;
    let mut hi = f32::NEG_INFINITY;
    let world = s.forward(Vec3::ZERO, &s.rest_rotations, None);
    for (j, (r, p)) in world.iter().enumerate() {
        for q in [Some(*p), s.end_offsets[j].map(|e| *p + *r * e)].into_iter().flatten() {
            lo = lo.min(q.y);
            hi = hi.max(q.y);
        }
    }
    let h = hi - lo;
    if !h.is_finite() || h < 3.0 {
        1.0
    } else if h < 300.0 {
        0.01
    } else {
        0.001
    }
}

/// Read a BVH file.
pub fn read(path: &Path, opts: &BvhOptions) -> Result<Motion, MotionError> {
    let bytes = super::read_bytes(path)?;
    parse(path, &bytes, opts)
}

/// Parse BVH text; `path` is only for errors.
pub fn parse(path: &Path, bytes: &[u8], opts: &BvhOptions) -> Result<Motion, MotionError> {
    let text = std::str::from_utf8(bytes)
        .map_err(|e| MotionError::invalid(path, At::default(), "text", format!("not UTF-8: {e}")))?;
    let mut t = Tokens::new(path, text);
    let h = parse_hierarchy(&mut t)?;
    t.expect("MOTION")?;
    t.expect("Frames:")?;
    let frames: usize = t
        .next("Frames")?
        .parse()
        .map_err(|_| t.err("Frames", "frame count is not a whole number"))?;
    t.expect("Frame")?;
    t.expect("Time:")?;
    let dt = t.float("Frame Time")?;
    if dt <= 0.0 {
        return Err(t.err("Frame Time", format!("{dt} s gives a zero or negative frame rate")));
    }
    let jn = h.names.len();
    let mut skeleton = Skeleton {
        kind: SkeletonKind::detect(&h.names),
        names: h.names,
        parents: h.parents,
        offsets: h.offsets,
        rest_rotations: vec![Quat::IDENTITY; jn],
        end_offsets: h.ends,
    };
    let scale = opts.scale.unwrap_or_else(|| guess_scale(&skeleton));
    for o in &mut skeleton.offsets {
        *o *= scale;
    }
    for e in skeleton.end_offsets.iter_mut().flatten() {
        *e *= scale;
    }
    let animated_t = h
        .channels
        .iter()
        .enumerate()
        .any(|(j, c)| j > 0 && c.iter().any(|c| matches!(c, Channel::Pos(_))));
    let total: usize = h.channels.iter().map(Vec::len).sum();
    if frames.saturating_mul(total) > 500_000_000 {
        return Err(t.err("Frames", format!("{frames} frames × {total} channels is too large")));
    }
    let mut root = Vec::with_capacity(frames);
    let mut rotations = Vec::with_capacity(frames * jn);
    let mut translations = animated_t.then(|| Vec::with_capacity(frames * jn));
    for f in 0..frames {
        // One line per frame, one value per channel (the BVH convention every exporter follows): a
        // short or long row is reported at its own line and frame, not where the values run out.
        let at = |line| At {
            line: Some(line),
            frame: Some(f),
        };
        match t.next_row() {
            None => {
                return Err(MotionError::invalid(
                    path,
                    at(t.line()),
                    "MOTION",
                    format!("the file ends after {f} of {frames} frames (truncated?)"),
                ));
            }
            Some((line, n)) if n != total => {
                return Err(MotionError::invalid(
                    path,
                    at(line),
                    "MOTION",
                    format!("{n} values on the frame's line; the hierarchy has {total} channels"),
                ));
            }
            Some(_) => {}
        }
        for j in 0..jn {
            let mut pos = skeleton.offsets[j];
            let mut q = Quat::IDENTITY;
            for ch in &h.channels[j] {
                let field = format!("channel of joint `{}`", skeleton.names[j]);
                let v = t.float(&field).map_err(|e| match e {
                    MotionError::Invalid {
                        path,
                        at,
                        field,
                        message,
                    } => MotionError::Invalid {
                        path,
                        at: At { frame: Some(f), ..at },
                        field,
                        message,
                    },
                    e => e,
                })?;
                match ch {
                    Channel::Pos(a) => pos[*a] = v * scale,
                    Channel::Rot(a) => {
                        let r = v.to_radians();
                        q *= match a {
                            0 => Quat::from_rotation_x(r),
                            1 => Quat::from_rotation_y(r),
                            _ => Quat::from_rotation_z(r),
                        };
                    }
                }
            }
            rotations.push(q.normalize());
            if j == 0 {
                root.push(pos);
            }
            if let Some(tr) = &mut translations {
                tr.push(pos);
            }
        }
    }
    if let Some(w) = t.peek() {
        return Err(t.err(
            "MOTION",
            format!("unexpected `{w}` after {frames} frames (frame count wrong?)"),
        ));
    }
    let m = Motion {
        source: path.to_path_buf(),
        fps: 1.0 / dt,
        skeleton,
        root_translation: root,
        rotations,
        translations,
        betas: None,
        gender: None,
    };
    m.validate()?;
    Ok(m)
}

/// Write a motion as BVH text (metres; ZXY rotation channels). Rest rotations other than identity
/// (glTF) are not representable in BVH's offset-only hierarchy and are baked by writing the full local
/// rotation, which keeps world poses but not the rest pose's look.
pub fn write(m: &Motion) -> String {
    let s = &m.skeleton;
    let jn = s.len();
    let animated: Vec<bool> = (0..jn).map(|j| j == 0 || m.translations.is_some()).collect();
    let mut out = String::from("HIERARCHY\n");
    fn children(s: &Skeleton, j: usize) -> Vec<usize> {
        (0..s.len()).filter(|&c| s.parents[c] == Some(j)).collect()
    }
    fn emit(s: &Skeleton, j: usize, depth: usize, animated: &[bool], out: &mut String) {
        let ind = "  ".repeat(depth);
        let kw = if j == 0 { "ROOT" } else { "JOINT" };
        let o = s.offsets[j];
        let _ = writeln!(
            out,
            "{ind}{kw} {}\n{ind}{{\n{ind}  OFFSET {} {} {}",
            s.names[j], o.x, o.y, o.z
        );
        let ch = if animated[j] {
            "6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
        } else {
            "3 Zrotation Xrotation Yrotation"
        };
        let _ = writeln!(out, "{ind}  CHANNELS {ch}");
        let kids = children(s, j);
        for c in &kids {
            emit(s, *c, depth + 1, animated, out);
        }
        if kids.is_empty() {
            let e = s.end_offsets[j].unwrap_or(Vec3::ZERO);
            let _ = writeln!(
                out,
                "{ind}  End Site\n{ind}  {{\n{ind}    OFFSET {} {} {}\n{ind}  }}",
                e.x, e.y, e.z
            );
        }
        let _ = writeln!(out, "{ind}}}");
    }
    emit(s, 0, 0, &animated, &mut out);
    let _ = writeln!(out, "MOTION\nFrames: {}\nFrame Time: {}", m.frames(), 1.0 / m.fps);
    // Values must come in hierarchy (depth-first) order, the order the reader assigns joint indices.
    let mut order = Vec::with_capacity(jn);
    fn dfs(s: &Skeleton, j: usize, order: &mut Vec<usize>) {
        order.push(j);
        for c in (0..s.len()).filter(|&c| s.parents[c] == Some(j)) {
            dfs(s, c, order);
        }
    }
    dfs(s, 0, &mut order);
    for f in 0..m.frames() {
        let rots = m.frame_rotations(f);
        let trs = m.frame_translations(f);
        let mut row = String::new();
        for &j in &order {
            if animated[j] {
                let p = if j == 0 {
                    m.root_translation[f]
                } else {
                    trs.map_or(s.offsets[j], |t| t[j])
                };
                let _ = write!(row, "{} {} {} ", p.x, p.y, p.z);
            }
            let (z, x, y) = rots[j].to_euler(EulerRot::ZXY);
            let _ = write!(row, "{} {} {} ", z.to_degrees(), x.to_degrees(), y.to_degrees());
        }
        out.push_str(row.trim_end());
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const SMALL: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation
  JOINT LeftUpLeg
  {
    OFFSET 10 0 0
    CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
    JOINT LeftLeg
    {
      OFFSET 0 -40 0
      CHANNELS 1 Zrotation
      End Site
      {
        OFFSET 0 -40 0
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
0 90 0 0 0 0   10 0 0 0 0 0   0
0 90 0 0 0 0   12 0 0 0 0 0   90
";

    #[test]
    fn reads_channels_units_and_position_channels() {
        let m = parse(Path::new("s.bvh"), SMALL.as_bytes(), &BvhOptions::default()).unwrap();
        assert_eq!(m.joints(), 3);
        assert!((m.fps - 25.0).abs() < 1e-3);
        // 120 units tall with the end site → centimetres.
        assert!((m.skeleton.offsets[1].x - 0.1).abs() < 1e-6);
        assert!((m.root_translation[0].y - 0.9).abs() < 1e-6);
        let w = m.world(1);
        // Frame 1: the leg joint translated to x = 0.12; the knee bent 90° about Z swings the end site.
        assert!((w[2].1 - Vec3::new(0.12, 0.5, 0.0)).length() < 1e-5, "{:?}", w[2].1);
        let tip = w[2].1 + w[2].0 * m.skeleton.end_offsets[2].unwrap();
        assert!((tip - Vec3::new(0.52, 0.5, 0.0)).length() < 1e-5, "{tip:?}");
    }

    #[test]
    fn channel_order_is_respected() {
        // Same numbers, two orders: the products differ, as BVH intends.
        let a = SMALL.replace("Xrotation Yrotation Zrotation", "Zrotation Yrotation Xrotation");
        let row = "0 0 0 30 40 50   10 0 0 0 0 0   0\n";
        let mk = |s: &str| {
            format!(
                "{}{row}",
                s.split("Frames: 2").next().unwrap().to_string() + "Frames: 1\nFrame Time: 0.04\n"
            )
        };
        let m1 = parse(Path::new("a.bvh"), mk(SMALL).as_bytes(), &BvhOptions::default()).unwrap();
        let m2 = parse(Path::new("b.bvh"), mk(&a).as_bytes(), &BvhOptions::default()).unwrap();
        let (x, y, z) = (30f32.to_radians(), 40f32.to_radians(), 50f32.to_radians());
        let want1 = Quat::from_rotation_x(x) * Quat::from_rotation_y(y) * Quat::from_rotation_z(z);
        let want2 = Quat::from_rotation_z(x) * Quat::from_rotation_y(y) * Quat::from_rotation_x(z);
        assert!(m1.rotations[0].angle_between(want1) < 1e-5);
        assert!(m2.rotations[0].angle_between(want2) < 1e-5);
    }

    #[test]
    fn truncated_and_corrupt_files_are_errors() {
        let cut = &SMALL[..SMALL.len() - 6];
        let e = parse(Path::new("t.bvh"), cut.as_bytes(), &BvhOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.bvh") && e.contains("line 25") && e.contains("frame 1") && e.contains("12 values"),
            "{e}"
        );
        // A whole row missing: the end of the file, frame 1.
        let rows: Vec<&str> = SMALL.lines().collect();
        let short = rows[..rows.len() - 1].join("\n");
        let e = parse(Path::new("t.bvh"), short.as_bytes(), &BvhOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("frame 1") && e.contains("after 1 of 2 frames"), "{e}");
        // A short row in the middle is reported at its own line and frame, not where the values run
        // out (four values short on the first of two rows, the second row whole).
        let mid = SMALL.replace("0 90 0 0 0 0   10 0 0 0 0 0   0\n", "0 90 0 0 0 0   10 0 0\n");
        let e = parse(Path::new("t.bvh"), mid.as_bytes(), &BvhOptions::default())
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("line 24") && e.contains("frame 0") && e.contains("9 values"),
            "{e}"
        );
        // Errors name the line of the bad token (line 23 holds the frame time).
        let e = parse(
            Path::new("t.bvh"),
            SMALL.replace("Frame Time: 0.04", "Frame Time: x").as_bytes(),
            &BvhOptions::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("line 23") && e.contains("Frame Time"), "{e}");
        let nan = SMALL.replace("12 0 0 0 0 0   90", "12 0 0 nan 0 0   90");
        let e = parse(Path::new("t.bvh"), nan.as_bytes(), &BvhOptions::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains("LeftUpLeg") && e.contains("not finite"), "{e}");
        let zero = SMALL.replace("Frame Time: 0.04", "Frame Time: 0");
        assert!(
            parse(Path::new("t.bvh"), zero.as_bytes(), &BvhOptions::default())
                .unwrap_err()
                .to_string()
                .contains("frame rate")
        );
        let bad = SMALL.replace("Zrotation\n", "Wrotation\n");
        assert!(
            parse(Path::new("t.bvh"), bad.as_bytes(), &BvhOptions::default())
                .unwrap_err()
                .to_string()
                .contains("Wrotation")
        );
    }
}
