//! `sld machines`: the built-in profiles, one a line.

use sld::machine::Profile;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Print the full TOML of this profile (a name or a path) instead of the list.
    #[arg(long)]
    show: Option<String>,
}

pub fn run(_ctx: &super::Context, args: Args) -> anyhow::Result<()> {
    if let Some(name) = args.show {
        let profile = Profile::load(&name)?;
        print!("{}", toml::to_string(&profile.as_written())?);
        return Ok(());
    }
    for p in Profile::builtin() {
        println!("{:<20} {:<11} {}", p.name, p.kind, p.summary());
    }
    Ok(())
}
