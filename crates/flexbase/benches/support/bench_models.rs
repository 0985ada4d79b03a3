//! The two benchmark chains, loaded from `models/bench_*.urdf` with their overlays
//! (`models/bench_*.overlay.toml`: gravity, tool frame, elastic base). Shared by
//! `benches/core.rs`, `examples/kernel_calls.rs` and the tests through `#[path]`; this
//! directory has no `main.rs`, so cargo does not make it a target.

#![allow(dead_code)]

use flexbase::Model;

/// `bench_1p3`: elastic base tilt plus a planar 3-link arm, all about y.
pub fn bench_1p3() -> Model {
    flexbase::io::model_from_urdf_str(
        include_str!("../../../../models/bench_1p3.urdf"),
        Some(include_str!("../../../../models/bench_1p3.overlay.toml")),
    )
    .expect("models/bench_1p3 loads")
}

/// `bench_6p7`: 6-DoF elastic base (x, y, z, roll, pitch, yaw) and a 7-DoF arm.
pub fn bench_6p7() -> Model {
    flexbase::io::model_from_urdf_str(
        include_str!("../../../../models/bench_6p7.urdf"),
        Some(include_str!("../../../../models/bench_6p7.overlay.toml")),
    )
    .expect("models/bench_6p7 loads")
}

/// `panda_6dof`: the Panda on its 80 kg platform with a 6-DoF tyre base
/// (`models/panda_mobile_6dof.urdf`), the 7-DoF arm + 6-DoF base system.
pub fn panda_6dof() -> Model {
    flexbase::io::model_from_urdf_str(
        include_str!("../../../../models/panda_mobile_6dof.urdf"),
        Some(include_str!("../../../../models/panda_mobile_6dof.overlay.toml")),
    )
    .expect("models/panda_mobile_6dof loads")
}

/// A benchmark model by name (`bench_1p3` or `1p3`, `bench_6p7` or `6p7`, `panda_6dof` or `panda`), or `None`.
pub fn bench_model(name: &str) -> Option<Model> {
    match name {
        "bench_1p3" | "1p3" => Some(bench_1p3()),
        "bench_6p7" | "6p7" => Some(bench_6p7()),
        "panda_6dof" | "panda" => Some(panda_6dof()),
        _ => None,
    }
}
