"""What the resumable experiments share (posterior_calibration.py, design_study.py,
plan_while_unsure.py): their results kept in one JSON file as each unit of work ends."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from torchprox.io import atomic_write_text


class ResultStore:
    """``{"settings": ..., "results": {key: result}}`` in ``path``: an interrupted run reruns the
    same command and finds its finished units in :attr:`results`; a file written with other
    ``settings`` is refused (exits naming it), so results of two settings never mix.

    Args:
        path: the JSON file (created with its folder on the first :meth:`put`).
        settings: plain data; what makes two runs' results comparable.
    """

    def __init__(self, path: Path, settings: dict[str, Any]) -> None:
        self.path, self.settings = Path(path), settings
        self.results: dict[str, Any] = {}
        if self.path.exists():
            doc = json.loads(self.path.read_text())
            if doc.get("settings") != settings or "results" not in doc:
                raise SystemExit(f"{self.path} holds results of other settings {doc.get('settings')}; use another "
                                 "--out")
            self.results = doc["results"]

    def put(self, key: str, result: Any) -> None:
        """Keep ``result`` under ``key`` and rewrite the file atomically."""
        self.results[key] = result
        self.path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.path, json.dumps({"settings": self.settings, "results": self.results}, indent=1)
                          + "\n")
