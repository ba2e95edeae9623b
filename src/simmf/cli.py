"""The ``simmf`` command line. Thin: every command parses its options and calls one library function."""

from __future__ import annotations

import typer

app = typer.Typer(add_completion=False, no_args_is_help=True, help="simmf: semantics-aware multiagent motion forecasting")


@app.command()
def version() -> None:
    """Print the simmf version."""
    from simmf import __version__

    typer.echo(__version__)


def main() -> None:
    app()


if __name__ == "__main__":
    main()
