//! What a stage is: a source, a transform, a sink. Plus closure adapters for small stages and tests.

use std::marker::PhantomData;

use crate::error::StageError;
use crate::frame::FrameMeta;

/// Produces the stream. Must emit frames in strictly increasing (sequence, frame) order.
pub trait Source: Send + 'static {
    type Out: Send + 'static;

    /// The next frame, or `Ok(None)` at the end of the stream.
    fn next(&mut self) -> Result<Option<(FrameMeta, Self::Out)>, StageError>;

    /// How many frames the stream will have, if known (for progress bars).
    fn total_frames(&self) -> Option<u64> {
        None
    }
}

/// Turns one frame's payload into the next stage's payload: exactly one output per input, so the
/// runtime can account for every frame. One value per worker: per-worker state needs no locking.
pub trait Transform: Send + 'static {
    type In: Send + 'static;
    type Out: Send + 'static;

    fn apply(&mut self, meta: &FrameMeta, input: Self::In) -> Result<Self::Out, StageError>;

    /// The input ended normally (every frame was applied): release what the worker holds and say
    /// whether it ended well (an external process's exit status). An error fails the run. Not called
    /// when the run is cancelled or failed.
    fn finish(&mut self) -> Result<(), StageError> {
        Ok(())
    }
}

/// Consumes the stream. Sees every frame by reference (payloads are shared between fanned-out sinks).
pub trait Sink: Send + 'static {
    type In: Send + Sync + 'static;

    fn write(&mut self, meta: &FrameMeta, payload: &Self::In) -> Result<(), StageError>;

    /// The stream ended normally: make the output final (flush, fsync, rename).
    fn finish(&mut self) -> Result<(), StageError> {
        Ok(())
    }

    /// The run failed or was cancelled: discard partial output. Never called after `finish`.
    fn abort(&mut self) {}
}

/// A [`Source`] from a closure returning the next frame.
pub struct FnSource<F, O> {
    next: F,
    total: Option<u64>,
    _out: PhantomData<fn() -> O>,
}

/// Adapts `FnMut() -> Result<Option<(FrameMeta, O)>, StageError>` into a [`Source`].
pub fn source_fn<F, O>(total: Option<u64>, next: F) -> FnSource<F, O>
where
    F: FnMut() -> Result<Option<(FrameMeta, O)>, StageError> + Send + 'static,
    O: Send + 'static,
{
    FnSource {
        next,
        total,
        _out: PhantomData,
    }
}

impl<F, O> Source for FnSource<F, O>
where
    F: FnMut() -> Result<Option<(FrameMeta, O)>, StageError> + Send + 'static,
    O: Send + 'static,
{
    type Out = O;
    fn next(&mut self) -> Result<Option<(FrameMeta, O)>, StageError> {
        (self.next)()
    }
    fn total_frames(&self) -> Option<u64> {
        self.total
    }
}

/// A [`Transform`] from a closure.
pub struct FnTransform<F, I, O> {
    f: F,
    _types: PhantomData<fn(I) -> O>,
}

/// Adapts `FnMut(&FrameMeta, I) -> Result<O, StageError>` into a [`Transform`].
pub fn transform_fn<F, I, O>(f: F) -> FnTransform<F, I, O>
where
    F: FnMut(&FrameMeta, I) -> Result<O, StageError> + Send + 'static,
    I: Send + 'static,
    O: Send + 'static,
{
    FnTransform { f, _types: PhantomData }
}

impl<F, I, O> Transform for FnTransform<F, I, O>
where
    F: FnMut(&FrameMeta, I) -> Result<O, StageError> + Send + 'static,
    I: Send + 'static,
    O: Send + 'static,
{
    type In = I;
    type Out = O;
    fn apply(&mut self, meta: &FrameMeta, input: I) -> Result<O, StageError> {
        (self.f)(meta, input)
    }
}

/// A [`Sink`] from a closure; `finish` and `abort` do nothing.
pub struct FnSink<F, I> {
    f: F,
    _in: PhantomData<fn(&I)>,
}

/// Adapts `FnMut(&FrameMeta, &I) -> Result<(), StageError>` into a [`Sink`].
pub fn sink_fn<F, I>(f: F) -> FnSink<F, I>
where
    F: FnMut(&FrameMeta, &I) -> Result<(), StageError> + Send + 'static,
    I: Send + Sync + 'static,
{
    FnSink { f, _in: PhantomData }
}

impl<F, I> Sink for FnSink<F, I>
where
    F: FnMut(&FrameMeta, &I) -> Result<(), StageError> + Send + 'static,
    I: Send + Sync + 'static,
{
    type In = I;
    fn write(&mut self, meta: &FrameMeta, payload: &I) -> Result<(), StageError> {
        (self.f)(meta, payload)
    }
}
