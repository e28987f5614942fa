//! An encoding-neutral description of the small part of a USD layer the caches author: layer metadata,
//! a prim tree, attributes with a default value or with time samples streamed separately. The usda and
//! usdc encoders both consume it, so the two files of one cache say the same thing.

/// A metadata or attribute value (the subset of Sdf value types the caches need).
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Value {
    Token(String),
    String(String),
    Double(f64),
    AssetPath(String),
    IntArray(Vec<i32>),
    Vec2fArray(Vec<[f32; 2]>),
    Vec2dArray(Vec<[f64; 2]>),
    AssetPathArray(Vec<String>),
    /// Ordered entries; nested dictionaries allowed (value-clip metadata).
    Dictionary(Vec<(String, Value)>),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Specifier {
    Def,
    Over,
}

/// One attribute spec.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct AttrSpec {
    pub name: String,
    /// Sdf type name as written in usda, e.g. `point3f[]`.
    pub type_name: &'static str,
    pub uniform: bool,
    /// `interpolation` metadata for primvars / normals.
    pub interpolation: Option<&'static str>,
    pub default: Option<Value>,
    /// Index of this attribute's time-sample stream in the encoder, if it is animated in this layer.
    pub samples: Option<usize>,
}

impl AttrSpec {
    pub(crate) fn value(name: &str, type_name: &'static str, v: Value) -> Self {
        AttrSpec {
            name: name.into(),
            type_name,
            uniform: false,
            interpolation: None,
            default: Some(v),
            samples: None,
        }
    }

    pub(crate) fn declared(name: &str, type_name: &'static str) -> Self {
        AttrSpec {
            name: name.into(),
            type_name,
            uniform: false,
            interpolation: None,
            default: None,
            samples: None,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub(crate) struct PrimSpec {
    pub name: String,
    pub specifier: Specifier,
    pub type_name: Option<&'static str>,
    pub metadata: Vec<(String, Value)>,
    pub attrs: Vec<AttrSpec>,
    pub children: Vec<PrimSpec>,
}

#[derive(Clone, Debug, PartialEq, Default)]
pub(crate) struct LayerSpec {
    pub metadata: Vec<(String, Value)>,
    pub prims: Vec<PrimSpec>,
}
