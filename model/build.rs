//! `cfg(host_avx512)` when the machine that builds (and so runs) the tests has AVX-512F, and
//! `cfg(host_avx2)` when it has AVX2 + FMA: the hand-written kernels' tests are marked ignored, with
//! the reason, where their path cannot run, instead of passing by comparing burn's op with itself
//! (issue 22). The kernels themselves choose their path at run time; nothing but
//! `#[cfg_attr(.., ignore)]` on tests reads these.
fn main() {
    println!("cargo::rustc-check-cfg=cfg(host_avx512)");
    println!("cargo::rustc-check-cfg=cfg(host_avx2)");
    println!("cargo::rerun-if-changed=build.rs");
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx512f") {
            println!("cargo::rustc-cfg=host_avx512");
        }
        if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
            println!("cargo::rustc-cfg=host_avx2");
        }
    }
}
