"""One module per ``jaxrtg`` subcommand; each defines ``register(subparsers)``."""
