"""The ``sgd`` command line: one small typer module per subcommand.

Installed as the package ``sgd_cli`` (the source folder is ``commands/``) so that it
cannot clash with other distributions' top-level ``commands`` packages. Each module
parses options, calls the library in :mod:`sgd`, and renders the result; nothing
here is needed to use sgd as a library.
"""
