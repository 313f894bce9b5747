"""Command-line entry points of gpg_core (gpg-train, gpg-eval, gpg-demo)."""
