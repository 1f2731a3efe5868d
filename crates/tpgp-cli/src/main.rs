//! The `tpgp` command line tool.

fn main() -> anyhow::Result<()> {
    println!("tpgp {}", env!("CARGO_PKG_VERSION"));
    Ok(())
}
