"""The precision-sensitive paths on each CPU kind the suite meets (AVX2 only, AVX-512-BF16, AMX), with the CPU's
flags faked (`CUVO_CPU_FLAGS`): the default is fp32 everywhere, so results do not depend on the kind; `auto`
picks bf16 only where the (faked) CPU has bf16 units."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from cuvo.models.flow.accelerate.precision import CPU_FLAGS_ENV, DEFAULT_PRECISION, cpu_flags, resolve_precision

KINDS = {"avx2": "fpu sse4_2 avx avx2 fma", "avx512_bf16": "avx2 fma avx512f avx512bw avx512_bf16 avx512_vnni",
         "amx": "avx2 avx512f avx512_bf16 amx_tile amx_int8 amx_bf16"}
SIZE = (288, 544)  # the smallest 4:7-ish input the full pose network takes (as tests/vo/test_runner.py)
K = (300.0, 300.0, 279.5, 149.5)
pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.fixture(params=list(KINDS))
def cpu_kind(request, monkeypatch):
    monkeypatch.setenv(CPU_FLAGS_ENV, KINDS[request.param])
    return request.param


@pytest.fixture
def tiny_model(tiny_cuvo):
    return tiny_cuvo("full", flow_iters=1)


@pytest.fixture(scope="module")
def frames():
    rng = np.random.default_rng(4)
    base = rng.integers(0, 255, (SIZE[0] + 8, SIZE[1] + 8, 3), dtype=np.uint8)
    return [np.ascontiguousarray(base[k:k + SIZE[0], k:k + SIZE[1]]) for k in range(3)]


def test_faked_flags_decide_auto_and_nothing_else(cpu_kind):
    assert cpu_flags() == frozenset(KINDS[cpu_kind].split())
    assert resolve_precision("auto", "cpu") == ("fp32" if cpu_kind == "avx2" else "bf16")
    assert resolve_precision(DEFAULT_PRECISION, "cpu") == "fp32"


def test_runner_and_api_default_to_fp32_on_every_kind(cpu_kind, tiny_model, frames):
    import cuvo
    from cuvo.vo.frames import paper_view, prepare_frame
    from cuvo.vo.runner import VORunner

    runner = VORunner(tiny_model, K, size=SIZE, scale="raw")
    assert runner.precision.name == "fp32"
    assert VORunner(tiny_model, K, size=SIZE, precision="auto").precision.name == ("fp32" if cpu_kind == "avx2" else "bf16")
    seq = runner.run(list(frames))
    a, k = prepare_frame(frames[1], K, SIZE, paper_view(SIZE))
    b, _ = prepare_frame(frames[2], K, SIZE, paper_view(SIZE))
    with torch.inference_mode():
        out = tiny_model(a[None], b[None], k[None].float())  # the model's own fp32 forward
    np.testing.assert_allclose(seq.pairs[1].T_c0_c1, out.T_c0_c1[0].double().numpy(), atol=1e-5)
    vo = cuvo.VO(tiny_model, size=SIZE, scale="raw")
    result = vo.run(np.stack(frames), intrinsics=K)
    assert vo.precision == "fp32" and result.metadata["precision"] == "fp32"
    streamed = [vo.step(f, intrinsics=K) for f in frames]
    # streaming equals the whole run exactly in fp32 (same kernels, same batch of one)
    np.testing.assert_array_equal(np.stack(streamed), result.trajectory.T_w_c)
    assert vo.result().metadata["precision"] == "fp32"
