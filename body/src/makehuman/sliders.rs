//! MakeHuman's macro sliders and how they weight the macro shape targets (`targets/macrodetails`,
//! described by `macro.json`): each slider splits into the two targets around its value, and a
//! combined target's weight is the product of its parts' weights.

/// Slider values in [0, 1]; 0.5 is MakeHuman's default for each.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sliders {
    /// 0 female … 1 male.
    pub gender: f32,
    /// 0 (1 year) … 0.1875 (11) … 0.5 (25) … 1 (90).
    pub age: f32,
    pub muscle: f32,
    pub weight: f32,
    pub height: f32,
    pub proportions: f32,
}

impl Default for Sliders {
    fn default() -> Self {
        Sliders {
            gender: 0.5,
            age: 0.5,
            muscle: 0.5,
            weight: 0.5,
            height: 0.5,
            proportions: 0.5,
        }
    }
}

/// (target-name part, weight) pairs with non-zero weight.
type Parts = Vec<(&'static str, f32)>;

fn gender(s: &Sliders) -> Parts {
    vec![("female", 1.0 - s.gender), ("male", s.gender)]
}

fn age(s: &Sliders) -> Parts {
    let a = s.age;
    if a < 0.1875 {
        vec![("baby", 1.0 - a / 0.1875), ("child", a / 0.1875)]
    } else if a < 0.5 {
        let t = (a - 0.1875) / (0.5 - 0.1875);
        vec![("child", 1.0 - t), ("young", t)]
    } else {
        let t = (a - 0.5) / 0.5;
        vec![("young", 1.0 - t), ("old", t)]
    }
}

fn three(v: f32, lo: &'static str, mid: &'static str, hi: &'static str) -> Parts {
    if v < 0.5 {
        vec![(lo, 1.0 - 2.0 * v), (mid, 2.0 * v)]
    } else {
        vec![(mid, 2.0 - 2.0 * v), (hi, 2.0 * v - 1.0)]
    }
}

/// Every macro target file (relative to `targets/macrodetails`) with its weight for these sliders.
/// Ethnicity stays at MakeHuman's default, one third each.
pub fn target_weights(s: &Sliders) -> Vec<(String, f32)> {
    let mut out = Vec::new();
    let g = gender(s);
    let a = age(s);
    let m = three(s.muscle, "minmuscle", "averagemuscle", "maxmuscle");
    let w = three(s.weight, "minweight", "averageweight", "maxweight");
    for &(gn, gw) in &g {
        for &(an, aw) in &a {
            for race in ["african", "asian", "caucasian"] {
                out.push((format!("{race}-{gn}-{an}.target.gz"), gw * aw / 3.0));
            }
            for &(mn, mw) in &m {
                for &(wn, ww) in &w {
                    let base = gw * aw * mw * ww;
                    out.push((format!("universal-{gn}-{an}-{mn}-{wn}.target.gz"), base));
                    let h = s.height;
                    let (hn, hw) = if h < 0.5 {
                        ("minheight", 1.0 - 2.0 * h)
                    } else {
                        ("maxheight", 2.0 * h - 1.0)
                    };
                    out.push((format!("height/{gn}-{an}-{mn}-{wn}-{hn}.target.gz"), base * hw));
                    let p = s.proportions;
                    let (pn, pw) = if p < 0.5 {
                        ("uncommonproportions", 1.0 - 2.0 * p)
                    } else {
                        ("idealproportions", 2.0 * p - 1.0)
                    };
                    out.push((format!("proportions/{gn}-{an}-{mn}-{wn}-{pn}.target.gz"), base * pw));
                }
            }
        }
    }
    out.retain(|(_, w)| *w > 1e-6);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_weights() {
        let w = target_weights(&Sliders::default());
        let get = |n: &str| w.iter().find(|(k, _)| k == n).map(|x| x.1);
        // Default: half female, half male, young, average muscle and weight; height and proportions off.
        assert!((get("caucasian-male-young.target.gz").unwrap() - 0.5 / 3.0).abs() < 1e-6);
        assert!((get("universal-female-young-averagemuscle-averageweight.target.gz").unwrap() - 0.5).abs() < 1e-6);
        assert!(
            w.iter()
                .all(|(k, _)| !k.starts_with("height/") && !k.starts_with("proportions/"))
        );
        let tall = target_weights(&Sliders {
            height: 1.0,
            ..Sliders::default()
        });
        let hsum: f32 = tall.iter().filter(|(k, _)| k.starts_with("height/")).map(|x| x.1).sum();
        assert!((hsum - 1.0).abs() < 1e-5);
    }
}
