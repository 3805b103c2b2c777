"""Where a model's weights came from (`WeightsRecord`) and the network size that follows from it.

The weight loaders (`cuvo.weights`) attach a record to every `CUVO` they build (`model.weights_record`);
run.json and results.json keep its `to_json()`.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FlowWeightsRecord:
    """Official SEA-RAFT weights that replaced a checkpoint's flow network."""

    source: str
    """The file."""
    sha256: str
    """Its sha256 (hex)."""


@dataclass(frozen=True)
class WeightsRecord:
    """The weights a model was loaded from. Fields that do not apply are None (and left out of `to_json`)."""

    source: str | None = None
    """A bundled file's or a checkpoint's path, or "random"; None for a model built in code."""
    seed: int | None = None
    """The seed of random weights."""
    sha256: str | None = None
    """The sha256 (hex) of the weights file."""
    variant: str | None = None
    """The CUVO variant the checkpoint holds (`baseline`, `context`, `uncertainty`, `full`)."""
    flow_variant: str | None = None
    """The SEA-RAFT variant (`S`, `M`)."""
    network_size: tuple[int, int] | None = None
    """(H, W) the weights were trained at, when the checkpoint says."""
    flow_weights: FlowWeightsRecord | None = None
    """Official SEA-RAFT weights loaded over the checkpoint's flow network."""

    def to_json(self) -> dict:
        """The record as run.json / results.json write it: the fields that apply, in field order."""
        out = {}
        for name in ("source", "seed", "sha256", "variant", "flow_variant"):
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        if self.network_size is not None:
            out["network_size"] = list(self.network_size)
        if self.flow_weights is not None:
            out["flow_weights"] = {"source": self.flow_weights.source, "sha256": self.flow_weights.sha256}
        return out


def weights_record(model) -> WeightsRecord:
    """The model's `WeightsRecord`; an empty one for a model built in code."""
    return model.weights_record or WeightsRecord()


def network_size(model) -> tuple[int, int]:
    """(H, W) a model runs at by default: the size its weights were trained at when the checkpoint records it,
    else its `config.image_size`."""
    size = weights_record(model).network_size or model.config.image_size
    return int(size[0]), int(size[1])
