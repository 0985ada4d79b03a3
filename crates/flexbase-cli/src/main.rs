//! The `flexbase` command.
fn main() {
    println!("flexbase");
}
