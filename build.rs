//! Links `convoy-node`, the binary every node process runs, as a
//! position-dependent executable on Linux. A position-independent one has
//! its pointer tables (`.data.rel.ro`, 0.5 MB with OpenSSL linked in)
//! written by the loader at every start, and each of a hundred followers
//! then keeps its own copy resident; at a fixed address they stay clean,
//! shared file pages that are read only where used (BENCHMARKS.md, "A
//! follower's memory"). The price is that the binary's own code and data sit
//! at the same address in every process (libraries, stacks and the heap are
//! still randomised). `CONVOY_NODE_PIE=1` at build time keeps it
//! position-independent.

fn main() {
    println!("cargo:rerun-if-env-changed=CONVOY_NODE_PIE");
    let linux = std::env::var("CARGO_CFG_TARGET_OS").is_ok_and(|os| os == "linux");
    let pie = std::env::var_os("CONVOY_NODE_PIE").is_some_and(|v| !v.is_empty() && v != "0");
    if linux && !pie {
        println!("cargo:rustc-link-arg-bin=convoy-node=-no-pie");
    }
}
