//! Keeping the resident set flat over long sequences.
//!
//! glibc's malloc gives threads their own arenas (up to 8 per core). In the drape graph a frame's
//! buffers are allocated by one stage's thread and freed by another's, which fragments the arenas: the
//! resident set crept up with the sequence's length (measured, baseline t-shirt: 22 MiB at 100 frames,
//! 29–44 MiB at 10,000 frames depending on the sinks). With a single arena freed blocks are reused by
//! every thread and the peak stays within a few percent (33.7 vs 35.9 MiB for 100 vs 10,000 frames
//! with every sink on), at no measured cost in frames per second (notes/stages-perf.md).

/// Use one malloc arena for the whole process (glibc only; elsewhere a no-op). Call it first thing in
/// `main`, before threads start.
pub fn single_malloc_arena() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // glibc's mallopt(M_ARENA_MAX, 1); M_ARENA_MAX is -8 in <malloc.h>.
        unsafe extern "C" {
            fn mallopt(param: i32, value: i32) -> i32;
        }
        const M_ARENA_MAX: i32 = -8;
        // SAFETY: mallopt only sets an allocator parameter; it is called before other threads exist.
        unsafe {
            mallopt(M_ARENA_MAX, 1);
        }
    }
}
