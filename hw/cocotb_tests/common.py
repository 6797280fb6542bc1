"""What the cocotb test modules read from their environment: the design description and the model."""

from __future__ import annotations

import json
import os
from pathlib import Path

from famnn.model.fixed import FixedModel

ENV_DESC = "FAMNN_DESC"
ENV_FIXED = "FAMNN_FIXED"
ENV_LEARNER_DESC = "FAMNN_LEARNER_DESC"


def _path(var: str) -> Path:
    value = os.environ.get(var)
    if not value:
        raise RuntimeError(f"{var} is not set: start this cocotb module through famnn.hw.cosim")
    return Path(value)


def load_desc() -> dict:
    return json.loads(_path(ENV_DESC).read_text())


def load_fixed() -> FixedModel:
    return FixedModel.from_dict(json.loads(_path(ENV_FIXED).read_text()))


def load_learner_desc() -> dict:
    """The parsed sfam_learner.json (famnn.hw.learning.describe_learner)."""
    return json.loads(_path(ENV_LEARNER_DESC).read_text())
