"""Write `GraphSpec`s as ONNX (torch.export-based exporter, checked with onnxruntime) or TorchScript (traced),
and compare each file's outputs with eager PyTorch on the example inputs.

ONNX needs the `[export]` extra (onnx, onnxscript, onnxruntime). TorchScript is written with
`torch.jit.trace`, which PyTorch 2.13 marks deprecated; its warnings are silenced here because the format
is what a C++ (libtorch) deployment loads.
"""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np
import torch

from cuvo.errors import UserError

FORMATS = ("onnx", "torchscript")
SUFFIX = {"onnx": ".onnx", "torchscript": ".pt"}
OPSET = 18


def _eager_outputs(spec) -> list[np.ndarray]:
    with torch.no_grad():
        out = spec.module(*spec.inputs)
    out = out if isinstance(out, tuple) else (out,)
    return [t.detach().float().numpy() for t in out]


def _require(module: str):
    try:
        return __import__(module)
    except ImportError:
        raise UserError(f"ONNX export needs the '{module}' package (pip install 'cuvo[export]')") from None


def write_onnx(spec, path: Path) -> Path:
    """`spec` -> ONNX file at `path` (opset `OPSET`, weights inside the file)."""
    for module in ("onnx", "onnxscript"):
        _require(module)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporter's progress and torch.export's deprecation chatter
        program = torch.onnx.export(spec.module, spec.inputs, dynamo=True, input_names=spec.input_names,
                                    output_names=spec.output_names, opset_version=OPSET, external_data=False)
    program.save(str(path), external_data=False)
    return path


def write_torchscript(spec, path: Path) -> Path:
    """`spec` -> TorchScript file at `path`: `torch.export` graph, traced (shapes and control flow fixed)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        # trace torch.export's graph, not the module: its shapes are constants, while tracing the module
        # would make every size a traced tensor that the model's Python size arithmetic cannot take
        program = torch.export.export(spec.module, spec.inputs, strict=False)
        with torch.no_grad():
            traced = torch.jit.trace(program.module(), spec.inputs, check_trace=False)
        traced.save(str(path))
    return path


def run_onnx(path: Path, inputs, input_names) -> list[np.ndarray]:
    """The outputs of an ONNX file under onnxruntime (CPU) for `inputs`."""
    ort = _require("onnxruntime")
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(None, {name: t.numpy() for name, t in zip(input_names, inputs)})


def run_torchscript(path: Path, inputs) -> list[np.ndarray]:
    """The outputs of a TorchScript file for `inputs`."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        module = torch.jit.load(str(path))
    with torch.no_grad():
        out = module(*inputs)
    out = out if isinstance(out, tuple) else (out,)
    return [t.numpy() for t in out]


def compare(spec, fmt: str, path: Path) -> dict[str, dict[str, float]]:
    """{output: {"max_abs": ..., "max_ref": ...}}: the file's outputs against eager PyTorch."""
    reference = _eager_outputs(spec)
    got = run_onnx(path, spec.inputs, spec.input_names) if fmt == "onnx" else run_torchscript(path, spec.inputs)
    return {name: {"max_abs": float(np.abs(np.asarray(g, dtype=np.float64) - r).max()),
                   "max_ref": float(np.abs(r).max())}
            for name, g, r in zip(spec.output_names, got, reference)}


def export_graphs(specs, fmt: str, out_dir, check: bool = True, overwrite: bool = False, metadata: dict | None = None,
                  progress=None) -> dict:
    """Write every spec in `fmt` into `out_dir` (+ `export.json`: inputs, outputs, shapes, the check). Returns
    the record. Existing files are kept unless `overwrite`."""
    if fmt not in FORMATS:
        raise UserError(f"export format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    out = Path(out_dir)
    targets = [out / f"{spec.name}{SUFFIX[fmt]}" for spec in specs] + [out / "export.json"]
    existing = [str(p) for p in targets if p.exists()]
    if existing and not overwrite:
        raise UserError(f"{existing[0]} exists; pass --overwrite or another --out")
    out.mkdir(parents=True, exist_ok=True)
    record = {"format": fmt, "torch": torch.__version__, "graphs": {}, **(metadata or {})}
    for spec, target in zip(specs, targets):
        if progress is not None:
            progress(f"exporting {spec.name} -> {target}")
        (write_onnx if fmt == "onnx" else write_torchscript)(spec, target)
        entry = {"file": target.name, "inputs": {n: list(t.shape) for n, t in zip(spec.input_names, spec.inputs)},
                 "input_dtypes": {n: str(t.dtype).removeprefix("torch.") for n, t in zip(spec.input_names, spec.inputs)},
                 "outputs": spec.output_names}
        if check:
            entry["check_against_eager"] = compare(spec, fmt, target)
        record["graphs"][spec.name] = entry
    tmp = targets[-1].with_name("export.json.tmp")
    tmp.write_text(json.dumps(record, indent=2) + "\n", encoding="utf-8")
    os.replace(tmp, targets[-1])
    return record
