//! The `ehatune` binary: parse, run, print the error chain, exit 0/1/2.

use clap::Parser;

fn main() {
    let cli = ehatune_tuner::cli::Cli::parse();
    if let Err(e) = ehatune_tuner::cli::run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(ehatune_tuner::cli::exit_code(&e));
    }
}
