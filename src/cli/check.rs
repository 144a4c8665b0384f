//! `polarad check`: validate a scene and print its summary.

use super::SceneArgs;
use polarad::error::Result;

pub fn run(a: &SceneArgs) -> Result<()> {
    let scene = a.load()?;
    print!("{}", scene.summary());
    for w in scene.luminaire_warnings() {
        eprintln!("warning: {w}");
    }
    println!("ok");
    Ok(())
}
