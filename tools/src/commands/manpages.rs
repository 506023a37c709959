//! `dgv manpages DIR` (hidden): the manual pages, rendered from the clap definitions by
//! `clap_mangen`, so they cannot drift from `--help`.

use std::path::PathBuf;

use super::Error;

/// The arguments of `dgv manpages`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Directory the pages are written into (created if missing).
    pub dir: PathBuf,
}

pub fn exec(command: clap::Command, args: &Args) -> Result<(), Error> {
    std::fs::create_dir_all(&args.dir).map_err(|e| format!("{}: {e}", args.dir.display()))?;
    let command = command.name("dgv");
    write_page(&command, "dgv", &args.dir)?;
    for sub in command.get_subcommands().filter(|s| !s.is_hide_set()) {
        let name = format!("dgv-{}", sub.get_name());
        let page = sub.clone().display_name(name.clone()).bin_name(name.clone());
        write_page(&page.version(env!("CARGO_PKG_VERSION")), &name, &args.dir)?;
    }
    Ok(())
}

fn write_page(command: &clap::Command, name: &str, dir: &std::path::Path) -> Result<(), Error> {
    let path = dir.join(format!("{name}.1"));
    let mut out = Vec::new();
    clap_mangen::Man::new(command.clone()).render(&mut out)?;
    std::fs::write(&path, out).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(())
}
