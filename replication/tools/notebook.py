"""Paths and advice for the walkthrough notebooks (``notebooks/*.ipynb``).

A notebook's kernel runs in ``notebooks/``, JupyterLab may have been started
anywhere, and the paths come from environment variables (``make notebooks``
sets them). So every relative path is resolved against the repository root
(``config.ROOT``; the current directory for an installed package), and a
missing input is reported as what to do in a terminal, not as a CLI flag:

    from replication.tools import notebook
    nb = notebook.setup(needs=("samples",))
    nb.data_dir, nb.results_dir, nb.run(nb.models[0])     # TMMOE's run (tmmoe-cv for an extension profile)

Variables, with the defaults of ``make``: ``TMMOE_PROFILE`` (``fast``),
``DATA_DIR`` (``data``, ``data/smoke`` for the smoke profile), ``SOURCE_DIR``
(``DATA_DIR/surrogate``), ``RESULTS_DIR`` (``results``, or
``results/PROFILE``), ``FIG_SPLIT`` (``random``), ``FIG_FOLD`` (``0``).
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Mapping

from replication import config, profiles
from replication.errors import InputError

NEEDS = ("source", "samples", "runs", "baselines")
FIGURE_DURATION = 6


class NotebookInputError(InputError):
    """An input the notebook needs is missing; the message says what to run."""


def _resolve(value: str | os.PathLike, root: Path) -> Path:
    path = Path(value).expanduser()
    return path if path.is_absolute() else (root / path).resolve()


@dataclasses.dataclass(frozen=True)
class NotebookPaths:
    """Where a notebook reads from (absolute paths)."""

    profile: str
    data_dir: Path
    source_dir: Path
    results_dir: Path
    split: str
    fold: int

    @property
    def models(self) -> tuple[str, ...]:
        """The profile's deep models: ``("tmmoe", "lstm")``, or an extension profile's
        ``("tmmoe-cv", "lstm-cv")`` (docs/extension.md); TMMOE's first."""
        return tuple(profiles.PROFILES[self.profile].models)

    def run(self, model: str, duration: int = FIGURE_DURATION) -> Path:
        """The result file of ``model`` (one of :attr:`models`) for the notebook's split and fold."""
        return self.results_dir / "runs" / f"{model}_{int(duration)}s_{self.split}_f{self.fold}.json"

    def baselines(self, duration: int = FIGURE_DURATION) -> Path:
        return self.results_dir / "runs" / f"baselines_{int(duration)}s_{self.split}_f{self.fold}.json"

    def _make(self, target: str) -> str:
        args = "" if self.profile == "fast" else f" PROFILE={self.profile}"
        data = config.ROOT / ("data/smoke" if self.profile == "smoke" else "data")
        if self.data_dir != data.resolve():
            args += f" DATA_DIR={self.data_dir}"
        return f"make {target}{args}"

    def _missing(self, what: str, path: Path, target: str) -> NotebookInputError:
        return NotebookInputError(
            f"{what} not found", path=path,
            hint=f"In a terminal at the repository root ({config.ROOT}), run `{self._make(target)}`, then rerun "
                 "this cell; or point the notebook at existing outputs: set TMMOE_PROFILE, DATA_DIR and "
                 "RESULTS_DIR before starting JupyterLab, e.g. `make notebooks PROFILE=smoke`")

    def require(self, *needs: str) -> "NotebookPaths":
        """Check that the inputs in ``needs`` (of :data:`NEEDS`) exist; :class:`NotebookInputError` otherwise."""
        for need in needs:
            if need not in NEEDS:
                raise ValueError(f"unknown need {need!r}; one of {NEEDS}")
            if need == "source" and not (self.source_dir / "lane_markings.csv").is_file():
                raise self._missing("the trajectory source (lane_markings.csv and trajectory CSVs)",
                                    self.source_dir, "data")
            if need == "samples":
                path = self.data_dir / f"samples_{FIGURE_DURATION}s.npz"
                if not path.is_file():
                    raise self._missing("the training windows", path, "data")
            if need == "runs":
                for model in self.models:
                    if not self.run(model).is_file():
                        raise self._missing(f"the {model} run of split {self.split}, fold {self.fold}",
                                            self.run(model), "table1")
            if need == "baselines" and not self.baselines().is_file():
                raise self._missing("the baselines run", self.baselines(), "table1")
        return self

    def __str__(self) -> str:
        return (f"profile {self.profile}; data {self.data_dir}; source {self.source_dir}; "
                f"results {self.results_dir}; split {self.split}, fold {self.fold}")


def paths(environ: Mapping[str, str] | None = None, root: Path | None = None) -> NotebookPaths:
    """The notebook's paths from ``environ`` (default ``os.environ``), resolved against ``root``."""
    env = os.environ if environ is None else environ
    root = config.ROOT if root is None else Path(root)
    profile = env.get("TMMOE_PROFILE", "fast")
    if profile not in profiles.PROFILES:
        raise NotebookInputError(f"TMMOE_PROFILE={profile!r} is not a profile", column="TMMOE_PROFILE",
                                 hint=f"set it to one of: {', '.join(profiles.PROFILES)}")
    defaults = profiles.default_dirs(profiles.PROFILES[profile])     # make's defaults, from the same place
    data = _resolve(env.get("DATA_DIR") or defaults["data"], root)
    source = _resolve(env["SOURCE_DIR"], root) if env.get("SOURCE_DIR") else data / "surrogate"
    results = _resolve(env.get("RESULTS_DIR") or defaults["results"], root)
    fold_text = env.get("FIG_FOLD", "0")
    try:
        fold = int(fold_text)
    except ValueError:
        raise NotebookInputError(f"FIG_FOLD={fold_text!r} is not a fold number", column="FIG_FOLD",
                                 hint="set FIG_FOLD to 0, 1, ... before starting JupyterLab") from None
    return NotebookPaths(profile, data, source, results, env.get("FIG_SPLIT", "random"), fold)


def setup(needs=(), environ: Mapping[str, str] | None = None) -> NotebookPaths:
    """:func:`paths`, checked for ``needs``; the first cell of each notebook."""
    return paths(environ).require(*needs)
