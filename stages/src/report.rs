//! The quality report of a run (`drape run --report FILE.json`): per shot (sequence) and frame the share
//! of garment vertices inside the body before and after the push-out, the edge strain against the
//! template, and the garment's acceleration beside the body's; per shot the means and maxima and a
//! verdict against thresholds the user sets, so a farm step can fail a bad shot on the exit status.

use serde::{Deserialize, Serialize};

use crate::sinks::completion::CompletedSequence;
use crate::sinks::metrics::{FrameQuality, SequenceMetrics};

/// The report file's `format` field.
pub const FORMAT: &str = "drape-quality-report";
pub const VERSION: u32 = 1;

/// Limits of a passing shot; `None` leaves a check out.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Thresholds {
    /// Garment vertices inside the body after the push-out, in the worst frame, %.
    pub max_inside_percent: Option<f64>,
    /// Mean edge strain against the template over the shot, %.
    pub max_mean_strain_percent: Option<f64>,
    /// Largest strain of any edge in any frame, %.
    pub max_edge_strain_percent: Option<f64>,
    /// Jitter: the garment's mean vertex acceleration minus the body's, over the shot, m/s².
    pub max_jitter: Option<f64>,
}

impl Default for Thresholds {
    /// Chosen from measured drapes (notes/training.md, "The quality report"): the shipped model and
    /// the skinned template on the sample clips pass (worst: the baseline backflip shorts, 1.8 % inside
    /// after the push-out in one frame, 12.9 % mean strain, jitter −21 m/s²: the body's hands and feet
    /// move faster than any cloth); a noisy drape (per-frame noise of a few mm at 30 frames/s adds
    /// tens of m/s² of jitter) or a stretched or torn garment does not.
    fn default() -> Self {
        Thresholds {
            max_inside_percent: Some(2.0),
            max_mean_strain_percent: Some(25.0),
            max_edge_strain_percent: None,
            max_jitter: Some(5.0),
        }
    }
}

/// Mean and maximum of a figure over a shot's frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Stat {
    pub mean: f64,
    pub max: f64,
}

impl Stat {
    fn of(values: impl Iterator<Item = f64>) -> Option<Stat> {
        let (mut n, mut sum, mut max) = (0usize, 0.0, f64::NEG_INFINITY);
        for v in values {
            n += 1;
            sum += v;
            max = max.max(v);
        }
        (n > 0).then(|| Stat {
            mean: sum / n as f64,
            max,
        })
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ShotSummary {
    pub inside_percent: Option<Stat>,
    pub inside_after_percent: Option<Stat>,
    pub mean_strain_percent: Option<Stat>,
    pub max_strain_percent: Option<Stat>,
    pub garment_acceleration: Option<Stat>,
    pub body_acceleration: Option<Stat>,
    /// Garment acceleration minus the body's, means over the shot, m/s².
    pub jitter: f64,
}

/// One threshold applied to one shot.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Check {
    pub name: String,
    pub value: f64,
    pub limit: f64,
    pub pass: bool,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Shot {
    pub sequence: String,
    pub frames: usize,
    pub garment_vertices: usize,
    pub summary: ShotSummary,
    pub checks: Vec<Check>,
    pub pass: bool,
    pub per_frame: Vec<FrameQuality>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QualityReport {
    pub format: String,
    pub version: u32,
    pub thresholds: Thresholds,
    /// Every shot passed.
    pub pass: bool,
    pub shots: Vec<Shot>,
}

fn summarise(m: &SequenceMetrics) -> ShotSummary {
    let f = &m.per_frame;
    ShotSummary {
        inside_percent: Stat::of(f.iter().map(|q| q.inside_percent)),
        inside_after_percent: Stat::of(f.iter().filter_map(|q| q.inside_after_percent)),
        mean_strain_percent: Stat::of(f.iter().map(|q| q.mean_strain_percent)),
        max_strain_percent: Stat::of(f.iter().map(|q| q.max_strain_percent)),
        garment_acceleration: Stat::of(f.iter().filter_map(|q| q.garment_acceleration)),
        body_acceleration: Stat::of(f.iter().filter_map(|q| q.body_acceleration)),
        jitter: m.jitter(),
    }
}

fn checks(s: &ShotSummary, t: &Thresholds) -> Vec<Check> {
    // The inside check reads the share after the push-out; where the push-out was off, before it.
    let inside = s.inside_after_percent.or(s.inside_percent).map(|x| x.max);
    [
        ("max_inside_percent", t.max_inside_percent, inside),
        (
            "max_mean_strain_percent",
            t.max_mean_strain_percent,
            s.mean_strain_percent.map(|x| x.mean),
        ),
        (
            "max_edge_strain_percent",
            t.max_edge_strain_percent,
            s.max_strain_percent.map(|x| x.max),
        ),
        ("max_jitter", t.max_jitter, Some(s.jitter)),
    ]
    .into_iter()
    .filter_map(|(name, limit, value)| {
        let (limit, value) = (limit?, value?);
        Some(Check {
            name: name.into(),
            value,
            limit,
            pass: value <= limit,
        })
    })
    .collect()
}

/// One completed shot's figures, judged against `t`.
pub fn shot(c: &CompletedSequence, t: &Thresholds) -> Shot {
    let m = c.metrics.clone().unwrap_or_default();
    let summary = summarise(&m);
    let checks = checks(&summary, t);
    Shot {
        sequence: c.name.clone(),
        frames: m.frames,
        garment_vertices: m.garment_vertices,
        pass: checks.iter().all(|c| c.pass),
        checks,
        summary,
        per_frame: m.per_frame,
    }
}

/// The report of the completed shots, judged against `t`.
pub fn report(done: &[CompletedSequence], t: &Thresholds) -> QualityReport {
    judge(done.iter().map(|c| shot(c, t)).collect(), t)
}

/// A report of `shots` (made now or read from earlier reports), each judged again against `t`: a
/// threshold changed since a shot was draped changes its verdict, not its figures.
pub fn judge(mut shots: Vec<Shot>, t: &Thresholds) -> QualityReport {
    for s in &mut shots {
        s.checks = checks(&s.summary, t);
        s.pass = s.checks.iter().all(|c| c.pass);
    }
    QualityReport {
        format: FORMAT.into(),
        version: VERSION,
        thresholds: t.clone(),
        pass: shots.iter().all(|s| s.pass),
        shots,
    }
}

/// A threshold as a job file gives it: a number, or `"off"`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limit(pub Option<f64>);

/// A threshold that is not a number >= 0 (nor `off`), as given.
#[derive(Debug, thiserror::Error)]
pub enum BadLimit {
    #[error("{0} is not a limit >= 0")]
    Number(f64),
    #[error("`{0}` is not a number >= 0 or `off`")]
    Text(String),
}

impl Limit {
    /// A finite limit >= 0.
    pub fn at(v: f64) -> Result<Limit, BadLimit> {
        if v.is_finite() && v >= 0.0 {
            Ok(Limit(Some(v)))
        } else {
            Err(BadLimit::Number(v))
        }
    }
}

/// `off`, or a number >= 0 (the command line's form, and a job file's string form).
impl std::str::FromStr for Limit {
    type Err = BadLimit;
    fn from_str(s: &str) -> Result<Limit, BadLimit> {
        if s == "off" {
            return Ok(Limit(None));
        }
        let bad = || BadLimit::Text(s.into());
        let v: f64 = s.parse().map_err(|_| bad())?;
        Limit::at(v).map_err(|_| bad())
    }
}

impl<'de> Deserialize<'de> for Limit {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Limit, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Number(f64),
            Text(String),
        }
        match Raw::deserialize(d)? {
            Raw::Number(v) => Limit::at(v),
            Raw::Text(s) => s.parse(),
        }
        .map_err(serde::de::Error::custom)
    }
}

impl Serialize for Limit {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self.0 {
            Some(v) => s.serialize_f64(v),
            None => s.serialize_str("off"),
        }
    }
}

/// Thresholds given by name, each a number, `"off"`, or absent (the default).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GivenThresholds {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_inside_pct: Option<Limit>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_mean_strain_pct: Option<Limit>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_edge_strain_pct: Option<Limit>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_jitter: Option<Limit>,
}

impl GivenThresholds {
    /// The thresholds: each given one, else the default.
    pub fn resolve(&self) -> Thresholds {
        let d = Thresholds::default();
        let pick = |given: Option<Limit>, default: Option<f64>| given.map_or(default, |l| l.0);
        Thresholds {
            max_inside_percent: pick(self.max_inside_pct, d.max_inside_percent),
            max_mean_strain_percent: pick(self.max_mean_strain_pct, d.max_mean_strain_percent),
            max_edge_strain_percent: pick(self.max_edge_strain_pct, d.max_edge_strain_percent),
            max_jitter: pick(self.max_jitter, d.max_jitter),
        }
    }
}

impl QualityReport {
    /// One line per failed check: `shot: name value > limit`.
    pub fn failures(&self) -> Vec<String> {
        self.shots
            .iter()
            .flat_map(|s| {
                s.checks
                    .iter()
                    .filter(|c| !c.pass)
                    .map(move |c| format!("{}: {} {:.3} > {:.3}", s.sequence, c.name, c.value, c.limit))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(inside: f64, after: Option<f64>, strain: f64, acc: Option<(f64, f64)>) -> FrameQuality {
        FrameQuality {
            frame: 0,
            inside_percent: inside,
            inside_after_percent: after,
            mean_strain_percent: strain,
            max_strain_percent: 4.0 * strain,
            garment_acceleration: acc.map(|a| a.0),
            body_acceleration: acc.map(|a| a.1),
        }
    }

    fn shot(per_frame: Vec<FrameQuality>) -> CompletedSequence {
        CompletedSequence {
            id: 0,
            name: "walk_shorts".into(),
            files: vec![],
            metrics: Some(SequenceMetrics {
                frames: per_frame.len(),
                garment_acceleration: 3.0,
                body_acceleration: 1.0,
                per_frame,
                ..Default::default()
            }),
        }
    }

    #[test]
    fn stats_and_checks_follow_the_frames() {
        let done = [shot(vec![
            frame(2.0, Some(0.0), 1.0, None),
            frame(4.0, Some(0.5), 3.0, Some((3.0, 1.0))),
            frame(0.0, Some(0.25), 2.0, None),
        ])];
        let t = Thresholds {
            max_inside_percent: Some(0.4),
            max_mean_strain_percent: Some(2.0),
            max_edge_strain_percent: Some(20.0),
            max_jitter: Some(2.5),
        };
        let r = report(&done, &t);
        let s = &r.shots[0].summary;
        assert_eq!(s.inside_percent, Some(Stat { mean: 2.0, max: 4.0 }));
        assert_eq!(s.inside_after_percent, Some(Stat { mean: 0.25, max: 0.5 }));
        assert_eq!(s.mean_strain_percent, Some(Stat { mean: 2.0, max: 3.0 }));
        assert_eq!(s.garment_acceleration, Some(Stat { mean: 3.0, max: 3.0 }));
        // Inside after the push-out 0.5 > 0.4 fails; mean strain 2.0 <= 2.0, edge 12 <= 20 and jitter
        // 2.0 <= 2.5 pass.
        let verdicts: Vec<(&str, bool)> = r.shots[0].checks.iter().map(|c| (c.name.as_str(), c.pass)).collect();
        assert_eq!(
            verdicts,
            [
                ("max_inside_percent", false),
                ("max_mean_strain_percent", true),
                ("max_edge_strain_percent", true),
                ("max_jitter", true)
            ]
        );
        assert!(!r.pass);
        assert_eq!(r.failures(), ["walk_shorts: max_inside_percent 0.500 > 0.400"]);
        // Without the push-out's count the check reads the share before it; a check set to None is left out.
        let done = [shot(vec![frame(0.3, None, 1.0, None)])];
        let r = report(&done, &Thresholds { max_jitter: None, ..t });
        assert_eq!(r.shots[0].checks.len(), 3);
        assert_eq!(r.shots[0].checks[0].value, 0.3);
        assert!(r.pass);
    }
}
