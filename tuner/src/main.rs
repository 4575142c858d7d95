//! The `ehatune` binary: parse, run, print the error chain, exit 0/1/2 (130 interrupted).

use clap::Parser;

fn main() {
    ehatune_tuner::cli::ranks::main(|| {
        let cli = ehatune_tuner::cli::Cli::parse();
        // under MPI, ranks other than 0 take part in the commands that split their work
        if ehatune_tuner::distribute::is_worker()
            && !ehatune_tuner::cli::ranks::distributed(&cli.command)
        {
            return Ok(());
        }
        ehatune_tuner::cli::run(cli)
    })
}
