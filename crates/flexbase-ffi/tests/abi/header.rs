//! The committed header `include/flexbase.h` is what cbindgen generates from this crate.
//! To regenerate it: `FLEXBASE_REGENERATE_HEADER=1 cargo test -p flexbase-ffi --test abi header`.

use std::path::Path;

fn generate() -> String {
    let crate_dir = env!("CARGO_MANIFEST_DIR");
    let config = cbindgen::Config::from_file(Path::new(crate_dir).join("cbindgen.toml"))
        .expect("crates/flexbase-ffi/cbindgen.toml parses");
    let bindings = cbindgen::Builder::new()
        .with_crate(crate_dir)
        .with_config(config)
        .generate()
        .expect("cbindgen generates the header");
    let mut out = Vec::new();
    bindings.write(&mut out);
    String::from_utf8(out).expect("the header is UTF-8")
}

/// A stale header fails with the command that regenerates it.
#[test]
fn committed_header_is_current() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../include/flexbase.h");
    let fresh = generate();
    if std::env::var_os("FLEXBASE_REGENERATE_HEADER").is_some() {
        std::fs::write(&path, &fresh).expect("include/flexbase.h is writable");
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == fresh,
        "include/flexbase.h is stale (or missing): regenerate it with\n  \
         FLEXBASE_REGENERATE_HEADER=1 cargo test -p flexbase-ffi --test abi header\nand commit it"
    );
}
