//! placeholder
pub fn run(_q: bool, _j: Option<&std::path::Path>) -> anyhow::Result<()> { anyhow::bail!("todo") }
