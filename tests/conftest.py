"""Shared pytest fixtures. Tests use toy sizes; long ones carry ``@pytest.mark.slow``."""

from __future__ import annotations

import os

os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
os.environ.setdefault("MPLBACKEND", "Agg")
