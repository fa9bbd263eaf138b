"""The command line: every subcommand's parser and main."""
