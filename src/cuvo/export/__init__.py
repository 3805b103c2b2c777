"""Model export for deployment: ONNX and TorchScript graphs of the pose network and the full model at one
fixed input size (`cuvo export`, docs/export.md). `graphs` holds the tensor-only wrappers, `writers` the
files and their check against eager PyTorch."""
