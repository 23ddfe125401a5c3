"""The multi-model file: one drift model per gyro channel, with where it came from.

Format (JSON, never pickle)::

    {
      "format": "driftkf-models", "version": 1,
      "models": {"IMU[0].GyrX": {<driftkf-model dict>}, ...},
      "provenance": {"log": "...", "sha256": "...", "segments": [[t0, t1], ...],
                     "step": 0.04, "method": "gm", "selection": {...}}
    }

Channel names are the log reader's (``IMU[0].GyrX``, ``RAW_IMU.xgyro``...).
A single-model file (``"format": "driftkf-model"``) is accepted where a
model set is expected and then applies to every gyro channel.
"""

from __future__ import annotations

import json

from .._errors import InputError
from .._output import atomic_write_text, json_ready
from ._base import MODEL_FORMAT, model_from_dict, read_json

__all__ = ["MODELSET_FORMAT", "MODELSET_VERSION", "ModelSet", "load_models"]

MODELSET_FORMAT = "driftkf-models"
MODELSET_VERSION = 1
ANY_CHANNEL = "*"


class ModelSet:
    """Drift models by channel name, plus provenance.

    Parameters
    ----------
    models : dict of str -> DriftModel
        ``"*"`` is the model for any channel without its own.
    provenance : dict
    """

    def __init__(self, models, provenance=None):
        self.models = dict(models)
        self.provenance = dict(provenance or {})

    def for_channel(self, name):
        """The model of channel ``name`` (or the ``"*"`` model); None if neither."""
        if name in self.models:
            return self.models[name]
        return self.models.get(ANY_CHANNEL)

    def to_dict(self):
        return {
            "format": MODELSET_FORMAT,
            "version": MODELSET_VERSION,
            "models": {k: m.to_dict() for k, m in self.models.items()},
            "provenance": json_ready(self.provenance),
        }

    def save(self, path, *, force=False):
        """Write as JSON atomically; refuses an existing file unless ``force``."""
        atomic_write_text(
            path, json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n", force=force
        )

    @classmethod
    def load(cls, path):
        """Load a ``driftkf-models`` (or single ``driftkf-model``) JSON file.

        Raises
        ------
        InputError
            Not JSON, not a driftkf model file, or a model that does not load.
        FileNotFoundError
        """
        return cls.from_dict(read_json(path))

    @classmethod
    def from_dict(cls, d):
        """Rebuild from :meth:`to_dict` output, or from a single-model dict (applies to all)."""
        if isinstance(d, dict) and d.get("format") == MODEL_FORMAT:
            return cls({ANY_CHANNEL: model_from_dict(d)}, {"single_model": True})
        if not isinstance(d, dict) or d.get("format") != MODELSET_FORMAT:
            raise InputError(
                "not a driftkf model file (format must be driftkf-models or driftkf-model)"
            )
        version = d.get("version")
        if not isinstance(version, int) or version > MODELSET_VERSION:
            raise InputError(
                f"driftkf-models version {version!r} is not supported "
                f"(this driftkf reads up to {MODELSET_VERSION})"
            )
        models = d.get("models")
        if not isinstance(models, dict) or not models:
            raise InputError("driftkf-models file has no models")
        provenance = d.get("provenance") or {}
        if not isinstance(provenance, dict):
            raise InputError(
                f"driftkf-models provenance must be an object, got {type(provenance).__name__}"
            )
        return cls({str(k): model_from_dict(v) for k, v in models.items()}, provenance)


def load_models(path):
    """Load a ``driftkf-models`` (or single ``driftkf-model``) JSON file: :meth:`ModelSet.load`
    (kept for the correction modules that call it; the top-level ``driftkf.load_models`` is
    deprecated)."""
    return ModelSet.load(path)
