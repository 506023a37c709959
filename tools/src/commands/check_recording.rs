//! `dgv check-recording`: safety invariants over recordings ([`dgv_tools::safety_check`]).

use std::path::PathBuf;

use dgv_core::config::Config;
use dgv_tools::safety_check::check_recordings;

use super::Error;

/// The arguments of `dgv check-recording`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// .mcap files.
    pub files: Vec<PathBuf>,
    /// Config whose robot model (URDF) is checked against; the embedded default if absent.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

pub fn exec(args: &Args) -> Result<(), Error> {
    let config = match &args.config {
        Some(c) => Config::from_file(c)?,
        None => Config::embedded_default()?,
    };
    let report = check_recordings(&args.files, &config)?;
    for detail in &report.details {
        eprintln!("{detail}");
    }
    print!("{report}");
    if report.violations() > 0 {
        return Err("safety invariants violated".into());
    }
    Ok(())
}
