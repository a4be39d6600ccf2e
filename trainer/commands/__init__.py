"""`blurnav` subcommands, one module each: `add_subparser(sub)` declares its options and
`run(args)` parses nothing more and calls the library."""
