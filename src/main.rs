fn main() {
    std::process::exit(msk::cli::inproc::main(std::env::args_os()));
}
