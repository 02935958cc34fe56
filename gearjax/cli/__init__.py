"""Command-line interface (`gearjax COMMAND`); `main` is the entry point."""
from .app import main

__all__ = ["main"]
