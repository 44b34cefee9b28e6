//! `workbench`: parse the command line, run it, map errors to messages and exit codes.

use clap::Parser;

fn main() {
    let cli = workbench::app::cli::Cli::parse();
    let code = match workbench::app::cli::execute(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            e.exit_code()
        }
    };
    std::process::exit(code);
}
