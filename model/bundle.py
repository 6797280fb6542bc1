"""The versioned model file: FAMNN1, FAMNN2, NN3 and how they were made.

Format ``famnn-model`` version 2 is a JSON object::

    {"format": "famnn-model", "version": 2,
     "sha256": <hex digest of the canonical JSON of "payload">,
     "payload": {"famnn1": {...}, "famnn2": {...}, "nn3": {...}, "meta": {...},
                 "fixed": {"quantised": {...}, "trained": {...}}}}

Version 1 is the same without ``fixed``; it is still read. Floats are
written with Python's shortest round-trip repr, so a load gives back exactly
the numbers saved; integer models are integers. A reader refuses versions
it does not know.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from famnn.model.core.io import atomic_write_text
from famnn.model.core.params import WorldParams
from famnn.model.fixed import FixedModel
from famnn.model.nn3 import NN3
from famnn.model.sfam import SFAM

FORMAT = "famnn-model"
VERSION = 2
READABLE = (1, 2)
FILENAME = "model.json"


class ModelFileError(ValueError):
    """A model file that cannot be used; the message names the file and the fault."""


def _canonical(obj) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()


@dataclass
class TrainedModel:
    famnn1: SFAM
    famnn2: SFAM
    nn3: NN3
    meta: dict = field(default_factory=dict)
    fixed: dict = field(default_factory=dict)  # source name -> famnn.model.fixed.FixedModel

    def world_params(self):
        """The world parameters the model was trained with (the sensor model is part of the model)."""
        return WorldParams(**self.meta["world"]) if self.meta.get("world") else WorldParams()

    def to_payload(self) -> dict:
        return {
            "famnn1": self.famnn1.to_dict(),
            "famnn2": self.famnn2.to_dict(),
            "nn3": self.nn3.to_dict(),
            "meta": self.meta,
            "fixed": {k: v.to_dict() for k, v in self.fixed.items()},
        }

    def save(self, directory) -> Path:
        payload = self.to_payload()
        doc = {
            "format": FORMAT,
            "version": VERSION,
            "sha256": hashlib.sha256(_canonical(payload)).hexdigest(),
            "payload": payload,
        }
        path = Path(directory) / FILENAME
        atomic_write_text(path, json.dumps(doc, indent=1, sort_keys=True) + "\n")
        return path

    @classmethod
    def load(cls, path) -> TrainedModel:
        path = Path(path)
        if path.is_dir():
            path = path / FILENAME
        if not path.exists():
            raise ModelFileError(f"{path}: no model file here (train one with 'famnn train --out DIR')")
        try:
            doc = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise ModelFileError(f"{path}: not valid JSON (truncated or corrupted?): {e}") from None
        if not isinstance(doc, dict) or doc.get("format") != FORMAT:
            raise ModelFileError(f"{path}: not a famnn model file (format must be {FORMAT!r})")
        if doc.get("version") not in READABLE:
            raise ModelFileError(
                f"{path}: model format version {doc.get('version')!r} is not supported "
                f"(this reads {', '.join(map(str, READABLE))})"
            )
        payload = doc.get("payload")
        if hashlib.sha256(_canonical(payload)).hexdigest() != doc.get("sha256"):
            raise ModelFileError(f"{path}: checksum mismatch: the file was modified or corrupted")
        try:
            return cls(
                famnn1=SFAM.from_dict(payload["famnn1"]),
                famnn2=SFAM.from_dict(payload["famnn2"]),
                nn3=NN3.from_dict(payload["nn3"]),
                meta=payload.get("meta", {}),
                fixed={k: FixedModel.from_dict(v) for k, v in payload.get("fixed", {}).items()},
            )
        except (KeyError, TypeError, ValueError) as e:
            raise ModelFileError(f"{path}: bad model contents: {e}") from None
