//! One module per subcommand: its clap arguments and its `run`.

pub mod import_makehuman;
pub mod inspect;
pub mod rig;
