"""The ``simmf`` command line. Thin: every command parses its options and calls one library function.

Errors that users cause (bad paths, corrupted caches, invalid configs) are printed as one line
``simmf: error: ...`` with exit code 2, never as a traceback.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

app = typer.Typer(
    add_completion=False, no_args_is_help=True, help="simmf: semantics-aware interactive multiagent motion forecasting"
)
F = TypeVar("F", bound=Callable[..., Any])


def user_errors(fn: F) -> F:
    """Report expected user errors as one clear line (exit code 2)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from simmf.scene.cache import CacheError

        try:
            return fn(*args, **kwargs)
        except (CacheError, ValueError, KeyError, FileNotFoundError, IndexError) as e:
            msg = e.args[0] if isinstance(e, KeyError) and e.args else e
            typer.echo(f"simmf: error: {msg}", err=True)
            raise typer.Exit(code=2) from None

    return wrapper  # type: ignore[return-value]


@app.command()
def version() -> None:
    """Print the simmf version."""
    from simmf import __version__

    typer.echo(__version__)


@app.command()
@user_errors
def generate(
    out: Annotated[Path, typer.Option(help="output dataset directory")],
    scenes: Annotated[int, typer.Option(help="number of scenes")] = 200,
    seed: Annotated[int, typer.Option(help="random seed (same seed, same dataset)")] = 0,
    layout: Annotated[str, typer.Option(help="arterial | intersection | merge | town | mixed")] = "mixed",
    dt: Annotated[float, typer.Option(help="output timestep (s)")] = 0.5,
    duration: Annotated[float, typer.Option(help="scene duration (s)")] = 20.0,
) -> None:
    """Generate a synthetic driving dataset (train/val/test splits) into OUT."""
    from simmf.sources.synthetic import SyntheticConfig, generate_dataset

    cfg = SyntheticConfig(layout=layout, dt=dt, duration_s=duration)
    ds = generate_dataset(out, scenes, seed=seed, config=cfg, progress=True)
    counts = {s: len(ds.scene_ids(s)) for s in ds.splits}
    typer.echo(f"wrote {sum(counts.values())} scenes to {out} ({counts})")


@app.command()
@user_errors
def show(
    scene: Annotated[str, typer.Argument(help="scene .npz file, dataset directory, or synthetic:<layout>:<seed>")],
    out: Annotated[Path, typer.Option(help="output picture (.png or .svg)")] = Path("scene.png"),
    t: Annotated[int | None, typer.Option(help="timestep to draw (default: middle)")] = None,
    split: Annotated[str | None, typer.Option(help="split, when SCENE is a dataset directory")] = None,
    index: Annotated[str, typer.Option(help="scene index or id, when SCENE is a dataset directory")] = "0",
    history: Annotated[int, typer.Option(help="history steps to draw")] = 8,
) -> None:
    """Draw a scene: map layers, agents as oriented boxes / circles, their histories."""
    from simmf.sources.resolve import resolve_scene
    from simmf.viz.scene import plot_scene

    sc = resolve_scene(scene, split, index)
    plot_scene(sc, t=t, out=out, history_steps=history)
    typer.echo(f"wrote {out}")


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:  # pragma: no cover
        sys.exit(130)


if __name__ == "__main__":
    main()
