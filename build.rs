//! Points rosrust's message generator at the crate's own `.msg` files, so that building needs no ROS
//! installation and the generated MD5 sums are those of ROS's definitions.

fn main() {
    let dir = std::path::Path::new(&std::env::var("CARGO_MANIFEST_DIR").unwrap()).join("msg");
    println!("cargo:rustc-env=ROSRUST_MSG_PATH={}", dir.display());
    println!("cargo:rerun-if-changed=msg");
    println!("cargo:rerun-if-changed=build.rs");
}
