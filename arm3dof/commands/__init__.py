"""The command-line commands: one module per command, each with ``main(argv) -> int`` (see ``arm3dof.cli``)."""
