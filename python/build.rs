//! Compiles the shipped policies (`configs/pretrained/*.safetensors`) into the extension, so
//! an installed wheel needs no source tree: `OUT_DIR/pretrained.rs` is a table of
//! `(stem, bytes)` in file-name order.

use std::fmt::Write;
use std::path::Path;

fn main() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/pretrained");
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut stems: Vec<String> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| {
            let p = e.ok()?.path();
            (p.extension()? == "safetensors").then(|| p.file_stem()?.to_str().map(str::to_owned))?
        })
        .collect();
    stems.sort();
    let mut src = String::from("pub static PRETRAINED: &[(&str, &[u8])] = &[\n");
    for stem in &stems {
        let path = dir.join(format!("{stem}.safetensors"));
        println!("cargo:rerun-if-changed={}", path.display());
        writeln!(
            src,
            "    ({stem:?}, include_bytes!({:?})),",
            path.display().to_string()
        )
        .unwrap();
    }
    src.push_str("];\n");
    let out = Path::new(&std::env::var("OUT_DIR").unwrap()).join("pretrained.rs");
    std::fs::write(out, src).unwrap();
}
