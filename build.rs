//! Links libespeak-ng only when the `espeak` feature is on: the library is GPL-3, and a build
//! without the feature must not depend on it.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var_os("CARGO_FEATURE_ESPEAK").is_some() {
        println!("cargo:rustc-link-lib=dylib=espeak-ng");
    }
}
