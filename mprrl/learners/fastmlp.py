"""Forward and backward of the SAC learner's ReLU MLPs, written out by hand (no autograd).

Why: these MLPs are small (256 wide, batch 256), so autograd's graph bookkeeping, its gradients for
tensors nobody needs (the critic's weights in the actor's loss) and its temporaries cost as much as
the matmuls themselves on a CPU. tests/test_sac.py checks every gradient against autograd.

A layer is (W, b) in nn.Linear's layout, y = x W^T + b: W [out, in], b [out] for one MLP, or
W [n, out, in], b [n, out] for a stack of n MLPs evaluated as one batched matmul (x [n, N, in]).
With h_0 = x, h_l = relu(h_{l-1} W_l^T + b_l) for l < L and y = h_{L-1} W_L^T + b_L, and
g_L = dLoss/dy given, backpropagation is, for l = L..1:
    dLoss/dW_l = g_l^T h_{l-1}          dLoss/db_l = sum over rows of g_l
    g_{l-1} = (g_l W_l) * [h_{l-1} > 0]   (ReLU's derivative, read off the kept activation)
"""
import ctypes

import torch

_threshold_backward_ = torch.ops.aten.threshold_backward.grad_input  # g * [h > 0]: autograd's ReLU backward
_low_precision = None  # None: fp32 matmuls; torch.bfloat16: matmul operands rounded to bf16 (set_precision)


def keep_freed_memory():
    """Ask glibc to keep freed blocks in the heap. By default it hands the update's temporaries (blocks
    of 0.25-1 MB) back to the OS when they are freed and page-faults them in again in the next update
    (about 90 faults, 0.3 ms per update, measured). A no-op without glibc."""
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):
        return
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
    mallopt(M_MMAP_THRESHOLD, 32 << 20)  # blocks below 32 MB come from the heap (glibc's maximum)
    mallopt(M_TRIM_THRESHOLD, 256 << 20)  # and the heap keeps up to 256 MB free before shrinking


keep_freed_memory()


def set_precision(name):
    """'fp32' (fp32 matmuls) or 'bf16': matmul operands and products rounded to bf16 (accumulated in fp32
    by oneDNN), everything else in fp32; about 2x faster matmuls where the CPU has AVX512-BF16 or AMX."""
    global _low_precision
    _low_precision = {"fp32": None, "bf16": torch.bfloat16}[name]


def matmul(a, b):
    """a @ b, batched or not. Two shapes get a cheaper form of the same product: K = 1 (an outer product)
    is a broadcast multiply, and a narrow product (< 64 columns: the input layer's gradients) is
    computed as (b^T a^T)^T, which MKL runs 1.5-5x faster (measured on an AMD EPYC, one thread)."""
    if a.shape[-1] == 1:
        return a * b
    if b.shape[-1] < 64 <= a.shape[-2]:
        return matmul(b.transpose(-1, -2), a.transpose(-1, -2)).transpose(-1, -2)
    mm = torch.bmm if a.dim() == 3 else torch.mm
    if _low_precision is None:
        return mm(a, b)
    return mm(a.to(_low_precision), b.to(_low_precision)).float()


def linear(x, w, b):
    """x W^T + b, for one MLP ([N, in]) or a stack ([n, N, in]); in fp32 the bias is added by the BLAS call."""
    if _low_precision is not None:
        return matmul(x, w.transpose(-1, -2)) + b.unsqueeze(-2)
    if x.dim() == 3:
        return torch.baddbmm(b.unsqueeze(-2), x, w.transpose(-1, -2))
    return torch.addmm(b, x, w.t())


def forward(layers, x):
    """All activations [x, h_1, ..., h_{L-1}, y]: the backward reads them (ReLU applied in place)."""
    acts = [x]
    for l, (w, b) in enumerate(layers):
        x = linear(x, w, b)
        if l < len(layers) - 1:
            x = x.relu_()
        acts.append(x)
    return acts


def backward(layers, acts, g, param_rows=slice(None), input_rows=None, input_cols=slice(None)):
    """Backpropagate g = dLoss/dy through the layers of `forward(layers, x)` (acts).

    Returns ([(dW_1, db_1), ..., (dW_L, db_L)] or None, dLoss/dx or None). The weight gradients
    come from the rows `param_rows` of the batch only (None: no weight gradients), dLoss/dx is for
    the rows `input_rows` and columns `input_cols` (None: not computed); so one pass serves two losses
    on one batch, e.g. the critic's (its weights) and the actor's through the critic (the action only)."""
    grads = []
    for l in range(len(layers) - 1, -1, -1):
        w, h = layers[l][0], acts[l]
        if param_rows is not None:
            g_rows = g[..., param_rows, :]
            grads.append((matmul(g_rows.transpose(-1, -2), h[..., param_rows, :]).contiguous(), g_rows.sum(-2)))
        if l > 0:
            g = matmul(g, w)
            g = _threshold_backward_(g, h, 0.0, grad_input=g)  # in place: g is a fresh product
    dx = None if input_rows is None else matmul(g[..., input_rows, :], layers[0][0][..., input_cols])
    return (grads[::-1] if param_rows is not None else None), dx
