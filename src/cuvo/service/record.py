"""run.json's description of a run: one builder, so every entry point writes the same keys.

`RunWriter` (`cuvo.vo.writer`) adds the file keys (`format`, `trajectory`, `times`, `uncertainty`, `frames`,
`complete`) when it writes the file.
"""

from __future__ import annotations

from cuvo.service.inputs import describe_input
from cuvo.service.options import RunOptions


def run_record(options: RunOptions, sequence, runner, result=None) -> dict:
    """What produced a run: the options, the input `sequence` (`FrameSequence`), the `runner` (`VORunner`) and,
    once it is done, its `result` (`SequenceResult`: the timings; None before the run, when they are None)."""
    from cuvo.models.provenance import weights_record

    flow = runner.flow_source
    seconds = model_seconds = fps = None
    if result is not None:
        seconds, model_seconds = round(result.seconds, 3), round(result.model_seconds, 3)
        fps = round(result.frames / result.seconds, 4) if result.seconds > 0 else None
    ground_truth = options.ground_truth or (str(sequence.ground_truth_path)
                                            if getattr(sequence, "ground_truth_path", None) else None)
    return {
        "command": options.command,
        "input": describe_input(options.input),
        "dataset": sequence.dataset,
        "sequence": options.name or sequence.name,
        "intrinsics": [float(v) for v in sequence.intrinsics],
        "image_size": list(sequence.image_size) if sequence.image_size else None,
        "network_size": list(runner.size),
        "view": list(runner.view),
        "scale": runner.scale.describe(),
        "weights": weights_record(runner.model).to_json(),
        "variant": runner.model.config.variant,
        "flow": flow.name,
        "dis_preset": flow.describe_preset(),
        "flow_iters": runner.flow_iters if flow.uses_model_flow else None,
        "device": str(runner.device),
        "precision": runner.precision.name,
        "refine": runner.refine is not None,
        "batch_size": runner.batch_size,
        "timestamps": sequence.meta.get("timestamps"),
        "ground_truth": None if ground_truth is None else str(ground_truth),
        "open_args": options.open_args(),
        "seconds": seconds,
        "model_seconds": model_seconds,
        "fps": fps,
    }
