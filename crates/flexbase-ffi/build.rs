//! The ABI version (file `abi-version`, one integer): handed to the crate as
//! `FLEXBASE_ABI_VERSION`, and on Linux written into the shared library's SONAME,
//! `libflexbase_ffi.so.<abi>`, so that a binary built against one ABI never loads a library
//! of another. Bump it whenever a struct's layout, an enumerator's value or a function's
//! signature changes. No dependencies: building the library needs nothing but cargo.

fn main() {
    println!("cargo:rerun-if-changed=abi-version");
    let text = std::fs::read_to_string("abi-version").expect("crates/flexbase-ffi/abi-version");
    let abi: u32 = text.trim().parse().expect("abi-version holds one integer");
    println!("cargo:rustc-env=FLEXBASE_ABI_VERSION={abi}");
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libflexbase_ffi.so.{abi}");
    }
}
