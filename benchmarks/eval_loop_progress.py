"""Closed-loop evaluation, progress: one rich display with the scenes, the current stage and GS iterations."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


class Bar:
    """``with Bar(n_scenes) as bar``: ``stage(text)``, ``iterations(total)`` → a training callback, ``scene_done()``."""

    def __init__(self, scenes: int) -> None:
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self._progress = Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                                  TimeElapsedColumn())
        self._scenes = self._progress.add_task("scenes", total=scenes)
        self._stage = self._progress.add_task("stage", total=None)
        self._train: Any = None

    def __enter__(self) -> Bar:
        self._progress.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        self._progress.__exit__(*exc)

    def stage(self, text: str) -> None:
        """Show the stage now running."""
        self._progress.update(self._stage, description=text)
        self._progress.console.log(text)

    def iterations(self, total: int) -> Callable[[int, float, int], None]:
        """A ``train_splat`` progress callback drawing one bar per training run."""
        if self._train is not None:
            self._progress.remove_task(self._train)
        self._train = self._progress.add_task("GS training", total=total)

        def tick(it: int, psnr: float, count: int) -> None:
            self._progress.update(self._train, completed=it,
                                  description=f"GS training ({psnr:.1f} dB, {count:,} Gaussians)")

        return tick

    def scene_done(self) -> None:
        """One more scene finished."""
        self._progress.advance(self._scenes)
