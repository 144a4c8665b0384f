//! `polarad paper`: the seed paper's experiment (an application of the library).

use super::{check_out_dir, check_walks, progress::TerminalProgress};
use clap::Args;
use polarad::apps::paper;
use polarad::error::Result;
use std::path::PathBuf;

#[derive(Args)]
pub struct PaperArgs {
    /// Output directory.
    #[arg(long, default_value = "results/paper")]
    pub out: PathBuf,
    /// The room (default: the bundled scenes/paper_room.toml).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Walks of each Monte Carlo check (a = 0, 0.2, 0.6, 1).
    #[arg(long, default_value_t = 1_000_000)]
    pub walks: u64,
    /// Seed of the Monte Carlo checks.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

pub fn run(a: &PaperArgs, quiet: bool) -> Result<()> {
    check_walks(a.walks)?;
    check_out_dir(&a.out)?;
    let set = polarad::report::output::OutputSet::begin(&a.out)?;
    let opts = paper::PaperOptions {
        scene: a.scene.clone().unwrap_or_else(paper::default_scene),
        // Written as a set: into its temporary directory, then swapped in.
        out: set.dir().to_path_buf(),
        walks: a.walks,
        seed: a.seed,
    };
    let r = paper::run(&opts, &TerminalProgress::new(quiet))?;
    let tmp = set.dir().to_path_buf();
    set.commit()?;
    println!(
        "The seed paper's room ({}, {} patches): floor-centre illuminance against the Fresnel fraction a",
        opts.scene.display(),
        r.patches
    );
    print!("{}", paper::table_text(&r.rows));
    println!("finished in {:.1} s; wrote:", r.seconds);
    for f in &r.files {
        let f = f
            .strip_prefix(&tmp)
            .map_or(f.clone(), |rel| a.out.join(rel));
        println!("  {}", f.display());
    }
    Ok(())
}
