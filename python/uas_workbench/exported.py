"""A policy written by ``workbench export`` (``policy.safetensors`` + ``policy.json``), run with
numpy alone — the reference for other runtimes (PyTorch, ONNX, an autopilot).

The steps are those ``policy.json`` spells out:

0. with ``intruder_sort`` (a policy trained with ``algorithm.ppo.intruder_slots =
   "nearest_first"``): the intruder slots reordered nearest first, a stable sort by each
   slot's distance value; then with ``intruder_closest_approach`` (``algorithm.ppo.
   intruder_features = "closest_approach"``) each slot's Vref replaced by the closest
   approach's time and miss distance (the formula ``policy.json`` gives);
1. normalise: ``float32(clip((float64(obs) - mean) / sqrt(var + epsilon), -clip, clip))``
   (the identity when ``normalizer.enabled`` is false);
2. the actor: its Linear layers with PyTorch's layout (``y = x @ weight.T + bias``), each
   hidden one followed by the activation ``policy.json`` names for it (``tanh`` for the
   paper's ``Linear, tanh, Linear, tanh, Linear``; ``relu``; any depth);
3. the output is the Gaussian's mean: the deterministic action, which the environment clips to
   [-1, 1].

:meth:`ExportedPolicy.act` computes them as the Rust policy does — float32, each layer's sums
in its order, and the rational tanh of ``agents::ppo::network::fast_tanh`` (Eigen's, within a
few ulp of tanh) — and so gives its actions bit for bit (tested: the exported files alone
reproduce ``workbench eval``'s summary). :meth:`ExportedPolicy.act_reference` is the same
network in float64 with ``np.tanh``: what any framework computes, within about 1e-6 relative.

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
        if self.description.get("format_version") not in (1, 2, 3):
            raise ValueError(f"unsupported export format version {self.description.get('format_version')}")
        self.tensors = read_safetensors(directory / self.description["weights"])
        norm = self.description["normalizer"]
        self.normalize_enabled = bool(norm["enabled"])
        self.mean = np.asarray(norm["mean"], dtype=np.float64)
        self.var = np.asarray(norm["var"], dtype=np.float64)
        self.epsilon = float(norm["epsilon"])
        self.clip = float(norm["clip"])
        self.sort = self.description.get("intruder_sort")
        self.closest_approach = self.description.get("intruder_closest_approach")
        self.experiment = self.description["experiment"]
        self.obs_dim = int(self.description["observation"]["dim"])
        self.act_dim = int(self.description["action"]["dim"])
        self.algorithm = self.description.get("algorithm", "ppo")
        self.squash = self.description["action"].get("squash", "none")
        # PPO's state-independent log-std; SAC's is an output of the actor.
        self.log_std = self.tensors.get("log_std")

    def time_to_loss(self, slots) -> np.ndarray:
        """Each slot's predicted time to loss of separation (s; ``inf`` when none), as the
        sort's ``urgency`` says, from slots shaped ``(rows, count, width)``."""
        u = self.sort["urgency"]
        pos, vref = int(u["position"]), int(u["vref"])
        ps, vs, sep = float(u["position_scale_m"]), float(u["velocity_scale_mps"]), float(u["separation_m"])
        rx = slots[:, :, pos].astype(np.float64) * ps
        ry = slots[:, :, pos + 1].astype(np.float64) * ps
        ux = slots[:, :, vref].astype(np.float64) * vs
        uy = slots[:, :, vref + 1].astype(np.float64) * vs
        c = rx * rx + ry * ry - sep * sep
        a, b = ux * ux + uy * uy, rx * ux + ry * uy
        disc = b * b - a * c
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where((a == 0.0) | (b <= 0.0) | (disc < 0.0), np.inf, c / (b + np.sqrt(disc)))
        return np.where(c <= 0.0, 0.0, t)

    def sort_slots(self, obs) -> np.ndarray:
        """The observation(s) with the intruder slots nearest first, or most urgent first
        where the sort has an ``urgency`` (a copy; unchanged without ``intruder_sort``)."""
        x = np.array(obs, dtype=np.float32)
        if self.sort is None:
            return x
        start, width, count, key = (int(self.sort[k]) for k in ("start", "width", "count", "key"))
        rows = np.atleast_2d(x)
        slots = rows[:, start : start + width * count].reshape(len(rows), count, width)
        d = slots[:, :, key]
        if self.sort.get("urgency") is None:
            order = np.argsort(d, axis=1, kind="stable")
        else:
            t, d = self.time_to_loss(slots), d.astype(np.float64)
            soon = t <= float(self.sort["urgency"]["horizon_s"])
            # The key (0, t, d) within the horizon, (1, d, 0) beyond: lexsort's last key first.
            order = np.lexsort((np.where(soon, d, 0.0), np.where(soon, t, d), np.where(soon, 0.0, 1.0)), axis=-1)
        rows[:, start : start + width * count] = np.take_along_axis(slots, order[:, :, None], axis=1).reshape(
            len(rows), width * count
        )
        return rows.reshape(x.shape)

    def closest_approaches(self, obs) -> np.ndarray:
        """The observation(s) with each intruder slot's Vref replaced by the closest
        approach's time (over the horizon) and miss distance (over the position scale), as
        ``intruder_closest_approach`` says (a copy; unchanged without it)."""
        x = np.array(obs, dtype=np.float32)
        c = self.closest_approach
        if c is None:
            return x
        start, width, count, pos, vref = (int(c[k]) for k in ("start", "width", "count", "position", "vref"))
        ps, vs, h = float(c["position_scale_m"]), float(c["velocity_scale_mps"]), float(c["horizon_s"])
        rows = np.atleast_2d(x)
        slots = rows[:, start : start + width * count].reshape(len(rows), count, width)
        rx = slots[:, :, pos].astype(np.float64) * ps
        ry = slots[:, :, pos + 1].astype(np.float64) * ps
        ux = slots[:, :, vref].astype(np.float64) * vs
        uy = slots[:, :, vref + 1].astype(np.float64) * vs
        uu = ux * ux + uy * uy
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(uu > 0.0, np.clip((rx * ux + ry * uy) / uu, 0.0, h), 0.0)
        mx, my = rx - ux * t, ry - uy * t
        slots[:, :, vref] = (t / h).astype(np.float32)
        slots[:, :, vref + 1] = (np.sqrt(mx * mx + my * my) / ps).astype(np.float32)
        rows[:, start : start + width * count] = slots.reshape(len(rows), width * count)
        return rows.reshape(x.shape)

    def normalize(self, obs) -> np.ndarray:
        """The (sorted, closest-approach, then) normalised observation(s), float32."""
        x = self.closest_approaches(self.sort_slots(obs))
        if not self.normalize_enabled:
            return x
        z = (x.astype(np.float64) - self.mean) / np.sqrt(self.var + self.epsilon)
        return np.clip(z.astype(np.float32), -np.float32(self.clip), np.float32(self.clip))

    def _layers(self, which: str):
        for layer in self.description[which]["layers"]:
            yield self.tensors[layer["weight"]], self.tensors[layer["bias"]], layer["activation"]

    def _forward(self, which: str, obs) -> np.ndarray:
        """float32, as the Rust forward pass: each output starts at its bias and adds
        ``x_i · w_i`` input by input (no fused multiply-add), then the rational tanh."""
        x = np.atleast_2d(self.normalize(obs))
        for w, b, activation in self._layers(which):
            # terms[:, 0] = bias, terms[:, 1 + i] = x_i · w_i; a running sum adds them in order.
            terms = np.empty((x.shape[0], 1 + w.shape[1], w.shape[0]), np.float32)
            terms[:, 0] = b
            np.multiply(x[:, :, None], w.T[None, :, :], out=terms[:, 1:])
            h = np.add.accumulate(terms, axis=1, dtype=np.float32)[:, -1]
            x = _ACTIVATIONS[activation](h)
        return x

    def _forward_reference(self, which: str, obs) -> np.ndarray:
        h = np.asarray(self.normalize(obs), dtype=np.float64)
        for w, b, activation in self._layers(which):
            h = h @ w.astype(np.float64).T + b.astype(np.float64)
            if activation == "tanh":
                h = np.tanh(h)
            elif activation == "relu":
                h = np.maximum(h, 0.0)
        return h

    def _squash(self, out: np.ndarray) -> np.ndarray:
        """The deterministic action from the actor's output (``action.squash``)."""
        if self.squash == "tanh":
            return np.tanh(out[:, : self.act_dim]).astype(np.float32)
        return out

    def act(self, obs) -> np.ndarray:
        """Deterministic action(s) of raw observation(s) ``(obs_dim,)`` or ``(n, obs_dim)``:
        the Rust policy's, bit for bit for PPO (SAC's final tanh is numpy's, within 1 ulp)."""
        a = self._squash(self._forward("actor", obs))
        return a[0] if np.ndim(obs) == 1 else a

    __call__ = act

    def act_reference(self, obs) -> np.ndarray:
        """The same actions from float64 matrix products and ``np.tanh`` (float32 result)."""
        out = self._forward_reference("actor", obs)
        if self.squash == "tanh":
            out = np.tanh(out[..., : self.act_dim])
        return out.astype(np.float32)

    def value(self, obs) -> np.ndarray:
        """The critic's value(s) of raw observation(s), as the Rust critic computes them
        (PPO's state value; for SAC use ``q_value``)."""
        if self.algorithm == "sac":
            raise ValueError("a SAC export has Q networks: call q_value(obs, action)")
        if self.algorithm == "mappo":
            raise ValueError(
                "a MAPPO export's critic reads the observation and the global state "
                "(training only): it has no value of an observation alone")
        v = self._forward("critic", obs)[:, 0]
        return v[0] if np.ndim(obs) == 1 else v

    def q_value(self, obs, action, which: str = "critic") -> np.ndarray:
        """A SAC export's Q value(s) of raw observation(s) and action(s) (``critic`` is Q1,
        ``critic2`` Q2)."""
        x = np.concatenate([np.atleast_2d(np.asarray(obs, np.float32)), np.atleast_2d(np.asarray(action, np.float32))], axis=1)
        h = x.astype(np.float64)
        for w, b, activation in self._layers(which):
            h = h @ w.astype(np.float64).T + b.astype(np.float64)
            if activation == "tanh":
                h = np.tanh(h)
            elif activation == "relu":
                h = np.maximum(h, 0.0)
        q = h[:, 0].astype(np.float32)
        return q[0] if np.ndim(obs) == 1 else q


# `agents::ppo::network::fast_tanh`: Eigen's rational approximation of tanh (degree 13/6 on
# [-7.9, 7.9], clamped outside), float32 in the same operation order.
_CLAMP = np.float32(7.905311)
_A = [np.float32(c) for c in (-2.7607685e-16, 2.000188e-13, -8.604672e-11, 5.122297e-8, 1.4857224e-5, 6.3726193e-4, 4.8935246e-3)]
_B = [np.float32(c) for c in (1.1982584e-6, 1.185347e-4, 2.2684346e-3, 4.893525e-3)]


def _fast_tanh(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, -_CLAMP, _CLAMP)
    x2 = x * x
    p = x2 * _A[0] + _A[1]
    for a in _A[2:]:
        p = x2 * p + a
    p = p * x
    q = x2 * _B[0] + _B[1]
    for b in _B[2:]:
        q = x2 * q + b
    return p / q


# Each hidden layer's activation as `policy.json` names it (the head has "none"), as the
# Rust forward pass computes it in float32.
_ACTIVATIONS = {
    "tanh": lambda h: _fast_tanh(h),
    "relu": lambda h: np.maximum(h, np.float32(0.0)),
    "none": lambda h: h,
}


def load_exported(directory: str | os.PathLike) -> ExportedPolicy:
    """Reads a ``workbench export`` folder."""
    return ExportedPolicy(directory)
