"""The VO runner: frames in, trajectory out (streaming and sequence mode), scale policies, baselines and
incremental writers.

    from cuvo.vo import VORunner, RunWriter
    runner = VORunner(model, intrinsics=(fx, fy, cx, cy), scale="unit")
    T_w_c = runner.step(image, timestamp)                  # live
    result = runner.run(frames, writer=RunWriter("out/"))  # a sequence, written as it goes
"""

from cuvo.vo.baselines import ClassicalVO, constant_velocity_trajectory
from cuvo.vo.frames import prepare_frame
from cuvo.vo.runner import PairEstimate, SequenceResult, VORunner
from cuvo.vo.scale import FixedScale, GroundTruthScale, RawScale, ScalePolicy, UnitScale, parse_scale
from cuvo.vo.writer import RunWriter, TrajectoryWriter, UncertaintyWriter, read_uncertainty

__all__ = [
    "ClassicalVO",
    "FixedScale",
    "GroundTruthScale",
    "PairEstimate",
    "RawScale",
    "SequenceResult",
    "RunWriter",
    "ScalePolicy",
    "TrajectoryWriter",
    "UncertaintyWriter",
    "UnitScale",
    "VORunner",
    "constant_velocity_trajectory",
    "parse_scale",
    "prepare_frame",
    "read_uncertainty",
]
