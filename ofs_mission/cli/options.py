"""Options shared by several subcommands, defined once."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

import click

FC = TypeVar("FC", bound=Callable[..., object])


class FiniteFloatRange(click.FloatRange):
    """``click.FloatRange`` that also refuses nan and ±inf (click's range check lets nan through)."""

    name = "finite float range"

    def convert(self, value, param, ctx):  # type: ignore[no-untyped-def]
        import math

        rv = super().convert(value, param, ctx)
        if isinstance(rv, float) and not math.isfinite(rv):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return rv


FINITE_FLOAT = FiniteFloatRange()


camera_option = click.option(
    "--camera", default="mini4pro", show_default=True,
    help="Built-in camera profile (see `ofs cameras`) or a JSON profile file.",
)
output_dir_option = click.option(
    "-o", "--output", "output_dir", required=True, type=click.Path(file_okay=False),
    help="Output directory (created if missing).",
)
json_option = click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
ceiling_option = click.option(
    "--max-altitude", "ceiling_m", type=FiniteFloatRange(min=1.0, max=500.0), default=120.0, show_default=True,
    help="Altitude ceiling above home [m]: missions above it are refused (120 m is the EU/US limit; "
         "raise it only where you are authorised).",
)
force_option = click.option("--force", is_flag=True, help="Replace the results already in OUTPUT.")

_REACQ_LIMIT_OPTIONS = (
    click.option("--targets", "n_targets", type=int, default=24, show_default=True, help="Number of targets."),
    click.option("--max-images", type=int, default=150, show_default=True),
    click.option("--max-path-m", type=FINITE_FLOAT, default=2500.0, show_default=True),
    click.option("--max-time-s", type=FINITE_FLOAT, default=1500.0, show_default=True),
    click.option("--min-height-m", type=FINITE_FLOAT, default=15.0, show_default=True,
                 help="Lowest strip height above home."),
    click.option("--max-height-m", type=FINITE_FLOAT, default=120.0, show_default=True),
)
_REACQ_LIMIT_FIELDS = ("n_targets", "max_images", "max_path_m", "max_time_s", "min_height_m", "max_height_m")


def reacq_limit_options(f: Callable[..., Any]) -> Callable[..., Any]:
    """The operator's reacquisition limits (``--targets``, ``--max-images`` …), passed as one ``limits``."""

    @functools.wraps(f)
    def command(*args: Any, **kwargs: Any) -> Any:
        from ofs_mission.reacq.config import ReacqLimits

        limits = ReacqLimits(**{name: kwargs.pop(name) for name in _REACQ_LIMIT_FIELDS})
        return f(*args, limits=limits, **kwargs)

    for option in reversed(_REACQ_LIMIT_OPTIONS):
        command = option(command)
    return command



def parse_sortie(text: str | int | None, count: int, *, allow_all: bool = True) -> int | None:
    """``--sortie`` as a person writes it (1…N, or ``all``) → the 0-based index, or None for all.

    Sorties are numbered from 1 wherever a person sees them; the code and the JSON index from 0.
    """
    from ofs_mission.errors import MissionFormatError

    choices = f"1…{count}" + (" or all" if allow_all else "")
    if text is None or (allow_all and str(text).strip().lower() == "all"):
        if not allow_all:
            raise MissionFormatError(f"--sortie is required (choose {choices})")
        return None
    try:
        number = int(str(text).strip())
    except ValueError:
        raise MissionFormatError(f"--sortie must be a sortie number ({choices}), got {str(text)!r}") from None
    if not 1 <= number <= count:
        raise MissionFormatError(f"--sortie {number} of {count} does not exist (sorties are numbered {choices})")
    return number - 1


def sortie_option(*, allow_all: bool = True, default: str | None = None,
                  what: str = "Sortie") -> Callable[[FC], FC]:
    """``--sortie N`` (numbered from 1) or ``--sortie all``; see ``parse_sortie``."""
    extra = ", or 'all'" if allow_all else ""
    return click.option("--sortie", default=default, show_default=default is not None, metavar="N",
                        help=f"{what} number, counted from 1{extra}.")
