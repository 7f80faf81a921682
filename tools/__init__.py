"""The ``caudal`` command line: one program, one small module per subcommand."""
