"""Whether bf16 autocast pays off on a device: CUDA, or a CPU with native bf16 (AMX, AVX512-BF16).

On other CPUs (AVX2 only) PyTorch emulates bf16: one tiny-PSMNet/iResNet training step measured
18x slower under autocast than in float32 (52.3 s vs 2.9 s, iresnet-tiny, batch 4, 128x256, one
thread, on a loaded AVX2 machine), so ``amp`` defaults fall back to float32 there.
"""

from __future__ import annotations

import torch


def bf16_native(device: str = "cpu") -> bool:
    """True on CUDA and on CPUs with AMX tiles or AVX512-BF16 (where bf16 matmuls/convs are native)."""
    if torch.device(device).type != "cpu":
        return True
    cpu = torch.cpu
    return bool(getattr(cpu, "_is_amx_tile_supported", lambda: False)()
                or getattr(cpu, "_is_avx512_bf16_supported", lambda: False)())
