"""A policy written by ``workbench export`` (``policy.safetensors`` + ``policy.json``), run with
numpy alone — the reference for other runtimes (PyTorch, ONNX, an autopilot).

The steps are those ``policy.json`` spells out:

1. normalise: ``float32(clip((float64(obs) - mean) / sqrt(var + epsilon), -clip, clip))``
   (the identity when ``normalizer.enabled`` is false);
2. the actor: ``Linear, tanh, Linear, tanh, Linear`` with PyTorch's layout
   (``y = x @ weight.T + bias``);
3. the output is the Gaussian's mean: the deterministic action, which the environment clips to
   [-1, 1].

The tensors are read with a few lines of numpy (the safetensors format: an 8-byte header
length, a JSON header, raw little-endian data), so neither ``safetensors`` nor ``torch`` is
needed; ``safetensors.numpy.load_file`` reads the same file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

__all__ = ["ExportedPolicy", "load_exported", "read_safetensors"]

_DTYPES = {
    "F16": "<f2",
    "F32": "<f4",
    "F64": "<f8",
    "I8": "<i1",
    "I16": "<i2",
    "I32": "<i4",
    "I64": "<i8",
    "U8": "<u1",
    "BOOL": "?",
}


def read_safetensors(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Every tensor of a ``.safetensors`` file, as numpy arrays."""
    raw = Path(path).read_bytes()
    n = int.from_bytes(raw[:8], "little")
    header = json.loads(raw[8 : 8 + n])
    data = raw[8 + n :]
    tensors = {}
    for name, meta in header.items():
        if name == "__metadata__":
            continue
        start, end = meta["data_offsets"]
        dtype = np.dtype(_DTYPES[meta["dtype"]])
        tensors[name] = np.frombuffer(data[start:end], dtype=dtype).reshape(meta["shape"]).copy()
    return tensors


class ExportedPolicy:
    """The exported actor (and critic) with its normaliser, evaluated in float64 numpy."""

    def __init__(self, directory: str | os.PathLike):
        directory = Path(directory)
        self.description = json.loads((directory / "policy.json").read_text())
        if self.description.get("format") != "uas_workbench.policy":
            raise ValueError(f"{directory / 'policy.json'} is not a uas_workbench policy export")
        if self.description.get("format_version") != 1:
            raise ValueError(f"unsupported export format version {self.description.get('format_version')}")
        self.tensors = read_safetensors(directory / self.description["weights"])
        norm = self.description["normalizer"]
        self.normalize_enabled = bool(norm["enabled"])
        self.mean = np.asarray(norm["mean"], dtype=np.float64)
        self.var = np.asarray(norm["var"], dtype=np.float64)
        self.epsilon = float(norm["epsilon"])
        self.clip = float(norm["clip"])
        self.experiment = self.description["experiment"]
        self.obs_dim = int(self.description["observation"]["dim"])
        self.act_dim = int(self.description["action"]["dim"])
        self.log_std = self.tensors["log_std"]

    def normalize(self, obs) -> np.ndarray:
        """The normalised observation(s), float32."""
        x = np.asarray(obs, dtype=np.float32)
        if not self.normalize_enabled:
            return x
        z = (x.astype(np.float64) - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(z.astype(np.float32), -np.float32(self.clip), np.float32(self.clip))

    def _mlp(self, which: str, x: np.ndarray) -> np.ndarray:
        h = x.astype(np.float64)
        for layer in self.description[which]["layers"]:
            w = self.tensors[layer["weight"]].astype(np.float64)
            b = self.tensors[layer["bias"]].astype(np.float64)
            h = h @ w.T + b
            if layer["activation"] == "tanh":
                h = np.tanh(h)
        return h

    def act(self, obs) -> np.ndarray:
        """Deterministic action(s) of raw observation(s) ``(obs_dim,)`` or ``(n, obs_dim)``."""
        return self._mlp("actor", self.normalize(obs)).astype(np.float32)

    __call__ = act

    def value(self, obs) -> np.ndarray:
        """The critic's value(s) of raw observation(s)."""
        return self._mlp("critic", self.normalize(obs))[..., 0].astype(np.float32)


def load_exported(directory: str | os.PathLike) -> ExportedPolicy:
    """Reads a ``workbench export`` folder."""
    return ExportedPolicy(directory)
