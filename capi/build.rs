//! The shared library's SONAME: libattt2m.so.<ABI>, the ABI version of include/attt2m.h.
fn main() {
    let header = std::fs::read_to_string("../include/attt2m.h").expect("include/attt2m.h");
    let abi = header
        .lines()
        .find_map(|l| l.strip_prefix("#define ATTT2M_ABI_VERSION "))
        .and_then(|v| v.trim().parse::<u32>().ok())
        .expect("include/attt2m.h defines ATTT2M_ABI_VERSION");
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libattt2m.so.{abi}");
    }
    println!("cargo:rerun-if-changed=../include/attt2m.h");
}
