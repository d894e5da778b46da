"""Commands: the `vioquad` subcommands. Each module has `add_arguments(parser)` and `run(args)`;
it parses and checks its arguments, then calls the library (stack, campaigns, planning, outputs,
bench). Heavy imports stay inside `run`, so that `vioquad --help` is quick.
"""
