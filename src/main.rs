use clap::Parser;

fn main() {
    // Errors exit with status 1 (docs/design.md), command-line misuse included;
    // `--help` and `--version` are no errors.
    let cli = msk::cli::Cli::try_parse().unwrap_or_else(|e| {
        let _ = e.print();
        std::process::exit(if e.use_stderr() { 1 } else { 0 })
    });
    if let Err(e) = msk::cli::run(cli) {
        eprint!("{}", e.render());
        std::process::exit(1);
    }
}
