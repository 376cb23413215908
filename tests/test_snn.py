"""The spiking classifier (neurohand.snn): CUBA-LIF semantics on hand-computed examples, the
surrogate gradient chain (against autograd and finite differences), the C kernel against
the torch reference, lava-dl's fixed point, the loss, streaming, and a small training run."""

import math

import pytest
import torch

from neurohand.snn import (
    PAPER,
    CubaFunction,
    CubaParams,
    DenseBlock,
    SpikeRate,
    SpikingClassifier,
    Stepper,
    cuba_fixed,
    cuba_lif,
    delay_shift,
    fixed,
    kernel,
    predict,
    quantize_8bit,
    reference,
    surrogate,
)
from neurohand.snn.loss import spike_rate
from neurohand.training import networks

IMPLS = [pytest.param(reference, id="torch"), pytest.param(kernel, id="c")]


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Small matrices: one intra-op thread is faster and steadier on a shared machine."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


def _keep(n, params=PAPER, dtype=torch.float32):
    return (
        (1.0 - torch.tensor([params.current_decay], dtype=dtype)).expand(n),
        (1.0 - torch.tensor([params.voltage_decay], dtype=dtype)).expand(n),
    )


def _run(impl, x_steps, params=PAPER):
    """One neuron, one sample: x_steps (T,) -> (s, u, v) each (T,)."""
    x = torch.tensor(x_steps, dtype=torch.float32).reshape(1, -1, 1)
    zeros = torch.zeros(1, 1)
    s, u, v, _, _ = impl.forward(x, *_keep(1, params), params.threshold, zeros, zeros, True)
    return s.flatten(), u.flatten(), v.flatten()


# ---- forward semantics ----------------------------------------------------------------


@pytest.mark.parametrize("impl", IMPLS)
def test_update_order_reset_and_no_current_reset(impl):
    """x = 1, 0, 0 with decays 0.25 / 0.03: u = 1, .75, .5625 (the current keeps decaying
    through the spike); v = 1, then .97 * 1 + .75 = 1.72 > 1.25 fires (the new current
    enters the same step), then reset to 0: v = 0 + .5625."""
    s, u, v = _run(impl, [1.0, 0.0, 0.0])
    assert s.tolist() == [0.0, 1.0, 0.0]
    torch.testing.assert_close(u, torch.tensor([1.0, 0.75, 0.5625]))
    torch.testing.assert_close(v, torch.tensor([1.0, 1.72, 0.5625]))


@pytest.mark.parametrize("impl", IMPLS)
def test_fires_strictly_above_the_threshold(impl):
    """As lava-dl: v = 1.25 on the threshold does not fire; 1.25 + 2^-20 does. x = 1.25, 0, 0,
    0: u = 1.25, .9375, .703125, .52734375; v = 1.25 (no spike), .97 * 1.25 + .9375 = 2.15
    (spike), 0 + .703125, .97 * .703125 + .52734375 = 1.2094... (no spike)."""
    assert _run(impl, [1.25])[0].tolist() == [0.0]
    assert _run(impl, [1.25 + 2**-20])[0].tolist() == [1.0]
    assert _run(impl, [1.25, 0.0, 0.0, 0.0])[0].tolist() == [0.0, 1.0, 0.0, 0.0]


@pytest.mark.parametrize("impl", IMPLS)
def test_state_carries_between_calls(impl):
    torch.manual_seed(3)
    x = torch.randn(2, 30, 5)
    keep = _keep(5)
    z = torch.zeros(2, 5)
    whole = impl.forward(x, *keep, 1.25, z, z)
    first = impl.forward(x[:, :13], *keep, 1.25, z, z)
    second = impl.forward(x[:, 13:], *keep, 1.25, first[3], first[4])
    assert torch.equal(torch.cat([first[0], second[0]], 1), whole[0])
    assert torch.equal(torch.cat([first[2], second[2]], 1), whole[2])


def test_delay_shift_of_a_block():
    """One input spike at step 0 with weight 2: u = 2, 1.5, 1.125, .84375, ...; v = 2 (fires),
    1.5 (fires), 1.125, 1.125 * .97 + .84375 = 1.935 (fires), ... Each leaves the block one
    step later: out[t] = s[t-1], out[0] = 0."""
    block = DenseBlock(2, 2)
    with torch.no_grad():
        block.synapse.linear.weight.copy_(torch.tensor([[2.0, 0.0], [0.0, 0.0]]))
    x = torch.zeros(1, 2, 6)
    x[0, 0, 0] = 1.0
    s, _ = block.neuron(block.synapse(x))
    out = block(x)
    assert s[0, 0].tolist() == [1.0, 1.0, 0.0, 1.0, 0.0, 0.0]
    assert out[0, 0].tolist() == [0.0, 1.0, 1.0, 0.0, 1.0, 0.0]
    assert torch.equal(out[..., 1:], s[..., :-1]) and not out[..., 0].any()
    assert torch.equal(delay_shift(s, last=torch.ones(1, 2))[..., 0], torch.ones(1, 2))


def test_network_delays_one_step_per_layer():
    net = SpikingClassifier(1, 1, hidden=(1, 1))
    with torch.no_grad():
        for block in net.blocks:
            block.synapse.linear.weight.fill_(2.0)
    x = torch.zeros(1, 1, 5)
    x[..., 0] = 1.0
    assert net(x)[0, 0].tolist().index(1.0) == 3  # three blocks, three steps


# ---- surrogate and gradient chain -----------------------------------------------------


def test_surrogate_with_the_paper_parameters():
    assert PAPER.tau == pytest.approx(3.75) and PAPER.scale == pytest.approx(0.3)
    v = torch.tensor([1.25, 5.0, -2.5], dtype=torch.float64)
    expected = [0.04, 0.04 / math.e, 0.04 / math.e]  # c / (2 tau) = 0.3 / 7.5
    assert surrogate(v, 1.25, PAPER.tau, PAPER.scale).tolist() == pytest.approx(expected)


def _rho(v, p=PAPER):
    return p.scale / (2 * p.tau) * math.exp(-abs(v - p.threshold) / p.tau)


@pytest.mark.parametrize("backend", ["torch", "c"])
def test_backward_by_hand(backend):
    """x = 1, 0, 0 (spike at step 1, as above) and dL/ds = 0, 0, 1: the gradient passes the
    reset at step 1 unchanged (the reset is not differentiated)."""
    x = torch.tensor([[[1.0, 0.0, 0.0]]], requires_grad=True)
    s, _ = cuba_lif(x, PAPER.current_decay, PAPER.voltage_decay, backend=backend)
    (s * torch.tensor([0.0, 0.0, 1.0])).sum().backward()
    r = _rho(0.5625)
    ku, kv = 0.75, 0.97
    g_v = [kv * kv * r, kv * r, r]
    g_u2 = r
    g_u1 = ku * g_u2 + g_v[1]
    g_u0 = ku * g_u1 + g_v[0]
    assert x.grad.flatten().tolist() == pytest.approx([g_u0, g_u1, g_u2], rel=1e-6)
    assert g_u0 == pytest.approx(2.2309 * r) and g_u1 == pytest.approx(1.72 * r)


class _SurrogateSpike(torch.autograd.Function):
    """H(v - theta) (strictly above) with dS/dv = c / (2 tau) exp(-|v - theta| / tau),
    written out again."""

    @staticmethod
    def forward(ctx, v, p):
        ctx.save_for_backward(v)
        ctx.p = p
        return (v > p.threshold).to(v.dtype)

    @staticmethod
    def backward(ctx, grad):
        (v,) = ctx.saved_tensors
        p = ctx.p
        return p.scale / (2 * p.tau) * torch.exp(-(v - p.threshold).abs() / p.tau) * grad, None


def _autograd_chain(x, alpha_u, alpha_v, u0, v0, p):
    """The same neuron as a plain autograd graph, step by step: the reset subtracts a
    detached v s, so it takes no part in the gradient."""
    u, v, out = u0, v0, []
    for t in range(x.shape[1]):
        u = (1 - alpha_u) * u + x[:, t]
        v = (1 - alpha_v) * v + u
        s = _SurrogateSpike.apply(v, p)
        out.append(s)
        v = v - (v * s).detach()
    return torch.stack(out, 1)


def _inputs(batch, steps, n, dtype, shared, seed):
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, steps, n, generator=gen, dtype=dtype) * 0.6 + 0.1
    m = 1 if shared else n
    alpha_u = (0.25 + 0.1 * torch.rand(m, generator=gen, dtype=dtype)).requires_grad_()
    alpha_v = (0.03 + 0.02 * torch.rand(m, generator=gen, dtype=dtype)).requires_grad_()
    u0 = torch.randn(batch, n, generator=gen, dtype=dtype).requires_grad_()
    v0 = torch.randn(batch, n, generator=gen, dtype=dtype).requires_grad_()
    grad_s = torch.randn(batch, steps, n, generator=gen, dtype=dtype)
    return x.requires_grad_(), alpha_u, alpha_v, u0, v0, grad_s


@pytest.mark.parametrize("shared", [True, False])
def test_gradients_equal_the_autograd_chain(shared):
    """float64, with spikes and resets: x, decays (true derivatives) and initial state."""
    x, au, av, u0, v0, grad_s = _inputs(3, 40, 6, torch.float64, shared, seed=1)
    leaves = (x, au, av, u0, v0)
    s = CubaFunction.apply(*leaves, PAPER, "torch")[0]
    ours = torch.autograd.grad((s * grad_s).sum(), leaves)
    s_ref = _autograd_chain(*leaves, PAPER)
    expected = torch.autograd.grad((s_ref * grad_s).sum(), leaves)
    assert torch.equal(s, s_ref) and 0.1 < s.mean() < 0.5
    for a, b in zip(ours, expected):
        torch.testing.assert_close(a, b, rtol=1e-10, atol=1e-12)


def test_gradcheck_below_threshold():
    """gradcheck of the neuron's backward where it is a true derivative: no spike within
    the inputs' reach (threshold 10), and the spikes' gradient read as that of the smooth
    twin Phi(v) = (c/2) exp((v - theta)/tau), whose derivative below theta is the surrogate.
    Checks x, both decays (finite differences) and the initial state."""
    p = CubaParams(threshold=10.0)
    x, au, av, u0, v0, grad_s = _inputs(2, 12, 3, torch.float64, False, seed=2)
    x = (x * 0.1).detach().requires_grad_()

    def twin(x, au, av, u0, v0):
        s = CubaFunction.apply(x, au, av, u0, v0, p, "torch")[0]
        with torch.no_grad():
            _, _, v, _, _ = reference.forward(x, 1 - au, 1 - av, p.threshold, u0, v0)
            assert v.max() < p.threshold - 1
            phi = p.scale / 2 * torch.exp((v - p.threshold) / p.tau)
        return (grad_s * (s - s.detach() + phi)).sum()

    assert torch.autograd.gradcheck(twin, (x, au, av, u0, v0))


def test_gradcheck_linear_filter():
    """The reverse filter, decay and initial-state gradients that the chain is made of."""
    gen = torch.Generator().manual_seed(4)
    x = torch.randn(2, 9, 4, generator=gen, dtype=torch.float64, requires_grad=True)
    alpha = torch.rand(4, generator=gen, dtype=torch.float64).requires_grad_()
    y0 = torch.randn(2, 4, generator=gen, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(reference.LeakyFilter.apply, (x, alpha, y0))


# ---- C kernel against the torch reference ---------------------------------------------


@pytest.mark.parametrize("shared", [True, False])
@pytest.mark.parametrize("n", [1, 13, 64])
def test_c_kernel_equals_reference(n, shared):
    x, au, av, u0, v0, grad_s = _inputs(4, 150, n, torch.float32, shared, seed=n)
    results = {}
    for backend in ("torch", "c"):
        leaves = [t.detach().clone().requires_grad_() for t in (x, au, av, u0, v0)]
        s, u_last, v_last = CubaFunction.apply(*leaves, PAPER, backend)
        grads = torch.autograd.grad((s * grad_s).sum(), leaves)
        results[backend] = (s, u_last, v_last, grads)
    (s_t, u_t, v_t, g_t), (s_c, u_c, v_c, g_c) = results["torch"], results["c"]
    assert torch.equal(s_t, s_c) and torch.equal(u_t, u_c) and torch.equal(v_t, v_c)
    assert 0.05 < s_c.mean() < 0.6
    for a, b in zip(g_t, g_c):
        torch.testing.assert_close(b, a, rtol=2e-5, atol=1e-6)


def test_c_kernel_states_equal_reference_bit_for_bit():
    x, *_ = _inputs(3, 200, 37, torch.float32, True, seed=9)
    x = x.detach() * 2
    keep = _keep(37)
    z = torch.zeros(3, 37)
    ours = kernel.forward(x, *keep, 1.25, z, z, True)
    for a, b in zip(reference.forward(x, *keep, 1.25, z, z, True), ours):
        assert torch.equal(a, b)


@pytest.mark.parametrize(
    "options",
    [{}, {"learn_decays": True, "quantize_weights": True},
     {"fixed_point": True, "quantize_weights": True}],
)  # fmt: skip
def test_network_backends_agree(options):
    torch.manual_seed(5)
    nets = {
        b: SpikingClassifier(20, 4, hidden=(32, 16), backend=b, **options) for b in ("torch", "c")
    }
    nets["c"].load_state_dict(nets["torch"].state_dict())
    x = (torch.rand(3, 20, 80) < 0.3).float()
    labels = torch.tensor([0, 1, 3])
    out, grads = {}, {}
    for b, net in nets.items():
        out[b] = net(x)
        SpikeRate()(out[b], labels).backward()
        grads[b] = [p.grad for p in net.parameters()]
    assert torch.equal(out["torch"], out["c"]) and out["c"].any()
    assert len(grads["c"]) == (9 if options.get("learn_decays") else 3)
    for a, c in zip(grads["torch"], grads["c"]):
        torch.testing.assert_close(c, a, rtol=1e-4, atol=1e-6)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_tensors_run_the_torch_path():
    torch.manual_seed(6)
    net = SpikingClassifier(10, 3, hidden=(16,), quantize_weights=True)  # exact sums
    x = (torch.rand(2, 10, 50) < 0.3).float()
    expected = net(x)
    assert torch.equal(net.cuda()(x.cuda()).cpu(), expected)


# ---- fixed point ----------------------------------------------------------------------


def test_fixed_point_parameters():
    assert fixed.quantize_decay(0.25) == 1024 and fixed.quantize_decay(0.03) == 123
    assert fixed.threshold_mantissa(1.25) == 80 and fixed.threshold_mantissa(1.2999) == 83
    p = torch.tensor([2048 * 3973, -2048 * 3973, 4095, -4095])
    assert fixed.shift_right(p).tolist() == [1986, -1986, 0, 0]  # toward zero, not floor
    x = torch.tensor([1.7, -1.7, 0.5]) / 4096
    assert fixed.quantize_input(x).tolist() == [1, -1, 0]


def _fixed(x_steps, theta=1.25):
    x = torch.tensor(x_steps, dtype=torch.float32).reshape(1, 1, -1)
    s, u, v, _ = cuba_fixed(x, 0.25, 0.03, theta)
    return s.flatten().tolist(), u.flatten().tolist(), v.flatten().tolist()


def test_fixed_point_steps_by_hand():
    """x = 0.5, 0, 0: U = 2048, shr(2048 * 3072) = 1536, 1152; V = 2048, shr(2048 * 3973)
    + 1536 = 1986 + 1536 = 3522, shr(3522 * 3973) + 1152 = 3416 + 1152 = 4568. Negated
    input gives the negated states (shifts round toward zero)."""
    assert _fixed([0.5, 0, 0]) == ([0, 0, 0], [2048, 1536, 1152], [2048, 3522, 4568])
    assert _fixed([-0.5, 0, 0]) == ([0, 0, 0], [-2048, -1536, -1152], [-2048, -3522, -4568])


def test_fixed_point_threshold_eps_and_reset():
    """V = 5120 (exactly 1.25) does not fire (theta + eps); 5121 does and resets, the
    current is kept: U = shr(5121 * 3072) = 3840, V = 0 + 3840."""
    assert _fixed([1.25]) == ([0], [5120], [5120])
    assert _fixed([1.25 + 1 / 4096, 0]) == ([1, 0], [5121, 3840], [5121, 3840])
    # theta_q = trunc(64 x 1.2999) / 64 = 83 / 64 = 1.296875: 1.298 fires (V = 5316 > 5312)
    assert _fixed([1.298], theta=1.2999)[0] == [1]


def test_fixed_point_network_streams():
    """The integer neurons in a network: a block's neuron equals cuba_fixed, and the
    stepper gives the batch forward's spikes."""
    torch.manual_seed(8)
    net = SpikingClassifier(10, 3, hidden=(16,), quantize_weights=True, fixed_point=True)
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(3.0)
    x = (torch.rand(2, 10, 60) < 0.3).float()
    with torch.no_grad():
        expected = net(x)
        z = net.blocks[0].synapse(x)
        assert torch.equal(net.blocks[0].neuron(z)[0], cuba_fixed(z, 0.25, 0.03, 1.25)[0])
    assert expected.any()
    stepper = Stepper(net)
    steps = torch.stack([stepper.step(x[..., t]) for t in range(60)], dim=-1)
    assert torch.equal(steps, expected)


def _fixed_inputs(seed, batch=3, n=9, steps=150):
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(batch, n, steps, generator=gen) * 0.8
    return x, torch.randn(batch, n, steps, generator=gen)


@pytest.mark.parametrize("backend", ["torch", "c"])
def test_trainable_fixed_point_forward_is_cuba_fixed(backend):
    """The trainable integer neurons give cuba_fixed's spikes and integer states bit for bit,
    also across a state carried from one call to the next (non-paper decays and threshold,
    so that their quantisation shows)."""
    p = CubaParams(threshold=1.2999, current_decay=0.1, voltage_decay=0.0303)
    x, _ = _fixed_inputs(11)
    s, u, v, last = cuba_fixed(x, 0.1, 0.0303, 1.2999)
    first, state = fixed.cuba_fixed_lif(x[..., :61], 0.1, 0.0303, p, None, backend)
    second, ours = fixed.cuba_fixed_lif(x[..., 61:], 0.1, 0.0303, p, state, backend)
    assert torch.equal(torch.cat([first, second], -1), s) and 0.05 < s.mean() < 0.5
    assert torch.equal(state[0], u[..., 60])
    assert torch.equal(state[1], v[..., 60].masked_fill(s[..., 60] > 0, 0))
    assert all(a.dtype == torch.int64 and torch.equal(a, b) for a, b in zip(ours, last))


def test_c_fixed_forward_voltages_are_the_integers():
    """kernel.fixed_forward's pre-reset voltage is V / 4096 exactly, from a nonzero state."""
    x, _ = _fixed_inputs(12, n=37, steps=200)
    u0 = torch.randint(-6000, 6000, (3, 37))
    v0 = torch.randint(-6000, 5000, (3, 37))
    s, u, v, last = cuba_fixed(x, 0.25, 0.03, 1.25, (u0, v0))
    xt = x.transpose(1, 2).contiguous()
    ours = kernel.fixed_forward(xt, 3072, 3973, 5120, u0, v0)
    assert torch.equal(ours[0], s.transpose(1, 2))
    assert torch.equal(ours[1] * 4096, v.transpose(1, 2).float())
    assert torch.equal(ours[2], last[0]) and torch.equal(ours[3], last[1])


@pytest.mark.parametrize("backend", ["torch", "c"])
def test_trainable_fixed_point_backward_is_the_quantised_chain(backend):
    """dL/dx is reference.backward's chain on the integer forward's voltages V / 4096, with
    the quantised decays (1 - 410/4096, 1 - 124/4096) and threshold (trunc(64 x 1.2999) / 64
    = 83/64, so tau = 100 x 0.03 x 83/64), centred on theta_q + 0.01/4096 as lava-dl's."""
    p = CubaParams(threshold=1.2999, current_decay=0.1, voltage_decay=0.0303)
    x, grad_s = _fixed_inputs(13)
    x.requires_grad_()
    s, _ = fixed.cuba_fixed_lif(x, p.current_decay, p.voltage_decay, p, backend=backend)
    (s * grad_s).sum().backward()
    _, _, v, _ = cuba_fixed(x.detach(), p.current_decay, p.voltage_decay, p.threshold)
    theta_q = 83 / 64
    keep_u, keep_v = (torch.full((9,), k / 4096, dtype=torch.float64) for k in (3686, 3972))
    zeros = torch.zeros(3, 9, dtype=torch.float64)
    expected = reference.backward(
        *(t.transpose(1, 2).double() for t in (grad_s, v / 4096, s)), None, zeros, zeros,
        keep_u, keep_v, theta_q + 0.01 / 4096, 3 * theta_q, p.scale, False,
    )[0].transpose(1, 2)  # fmt: skip
    assert x.grad.abs().min() > 0  # every input step reaches some voltage
    torch.testing.assert_close(x.grad.double(), expected, rtol=2e-5, atol=1e-6)


def test_fixed_point_decays_are_not_learnable():
    with pytest.raises(ValueError, match="learn_decays and fixed_point"):
        SpikingClassifier(4, 2, hidden=(3,), learn_decays=True, fixed_point=True)


def test_fixed_point_network_trains():
    """40 Adam steps of lava-dl's integer network (8-bit weights) on the two-class task
    below: the loss falls to under a tenth, every weight matrix moves, and held-out samples
    are classified (the first loss is mostly the untrained network firing too much, so
    the loss alone would not show that the task was learnt)."""
    gen = torch.Generator().manual_seed(1)
    torch.manual_seed(1)
    x, y = _two_class_data(gen, 32)
    x_test, y_test = _two_class_data(gen, 64)
    net = SpikingClassifier(8, 2, hidden=(16,), quantize_weights=True, fixed_point=True)
    before = [w.detach().clone() for w in net.parameters()]
    optimizer = torch.optim.Adam(net.parameters(), lr=0.02)
    loss_fn = SpikeRate()
    losses = []
    for _ in range(40):
        loss = loss_fn(net(x), y)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    with torch.no_grad():
        final = loss_fn(net(x), y).item()
        assert (net.predict(x_test) == y_test).float().mean() >= 0.9
    assert final < 0.1 * losses[0], losses
    assert all(not torch.equal(a, b) for a, b in zip(before, net.parameters()))


# ---- weights, loss, prediction --------------------------------------------------------


def test_quantize_8bit():
    w = torch.tensor([0.1, -0.1, 5.0, -5.0, 1 / 64 + 1e-4], requires_grad=True)
    q = quantize_8bit(w)
    assert q.tolist() == [3 / 32, -3 / 32, 254 / 64, -4.0, 1 / 32]
    q.sum().backward()
    assert w.grad.tolist() == [1.0, 1.0, 0.0, 0.0, 1.0]


def test_spike_rate_loss_by_hand():
    """Rates (0.5, 0.25) and (0.25, 0.75); targets (0.5, 0.1) for label 0 and (0.1, 0.5)
    for label 1: (0 + 0.15^2) + (0.15^2 + 0.25^2) = 0.0225 + 0.085 = 0.1075."""
    s = torch.tensor([[[1, 1, 0, 0], [1, 0, 0, 0]], [[0, 0, 1, 0], [1, 1, 1, 0]]]).float()
    labels = torch.tensor([0, 1])
    assert (SpikeRate().true_rate, SpikeRate().false_rate) == (0.5, 0.1)  # the paper's
    assert SpikeRate()(s, labels).item() == pytest.approx(0.1075)
    assert SpikeRate(reduction="mean")(s, labels).item() == pytest.approx(0.1075 / 4)
    assert predict(s).tolist() == [0, 1]


def test_early_weighted_spike_rate_by_hand():
    """early_weight 4 over 4 steps: w = 5, 4, 3, 2 (sum 14), so the rates are 9/14, 5/14 and
    3/14, 12/14; the loss (9/14 - 0.5)^2 + (5/14 - 0.1)^2 + (3/14 - 0.1)^2 + (12/14 - 0.5)^2."""
    s = torch.tensor([[[1, 1, 0, 0], [1, 0, 0, 0]], [[0, 0, 1, 0], [1, 1, 1, 0]]]).float()
    labels = torch.tensor([0, 1])
    rates, targets = [9 / 14, 5 / 14, 3 / 14, 12 / 14], [0.5, 0.1, 0.1, 0.5]
    expected = sum((r - t) ** 2 for r, t in zip(rates, targets))
    assert SpikeRate(early_weight=4)(s, labels).item() == pytest.approx(expected)
    assert SpikeRate(early_weight=0)(s, labels).item() == pytest.approx(0.1075)  # lava-dl's
    # the same two spikes score a higher rate early than late
    early, late = torch.zeros(1, 1, 10), torch.zeros(1, 1, 10)
    early[..., :2], late[..., -2:] = 1, 1
    assert spike_rate(early, 4.0).item() > 0.2 > spike_rate(late, 4.0).item()
    with pytest.raises(ValueError, match="early_weight must be >= 0"):
        SpikeRate(early_weight=-1)


def test_the_training_loss_takes_the_early_weight_of_the_settings():
    out = (torch.rand(3, 4, 20, generator=torch.Generator().manual_seed(0)) < 0.3).float()
    labels = torch.tensor([0, 3, 1])
    early = networks.settings_for("snn", {"early_weight": 4.0})
    assert networks.loss("snn", out, labels, early).item() == pytest.approx(
        SpikeRate(early_weight=4.0)(out, labels).item())  # fmt: skip
    assert networks.settings_for("snn")["early_weight"] == 0.0  # the paper's loss by default
    assert networks.loss("snn", out, labels).item() == pytest.approx(
        SpikeRate()(out, labels).item())  # fmt: skip


# ---- streaming ------------------------------------------------------------------------


@pytest.mark.parametrize("quantize", [False, True])
def test_streaming_equals_batch(quantize):
    torch.manual_seed(7)
    net = SpikingClassifier(12, 4, hidden=(24, 16), quantize_weights=quantize)
    with torch.no_grad():
        for p in net.parameters():
            p.mul_(3.0)
    x = (torch.rand(3, 12, 120) < 0.2).float()
    with torch.no_grad():
        expected = net(x)
    assert expected.sum() > 20
    stepper = Stepper(net)
    steps = torch.stack([stepper.step(x[..., t]) for t in range(x.shape[-1])], dim=-1)
    assert torch.equal(steps, expected)
    assert torch.equal(stepper.predict(), predict(expected))
    stepper.reset()
    bounds = [0, 1, 17, 50, 51, 120]
    chunks = [stepper.run(x[..., a:b]) for a, b in zip(bounds[:-1], bounds[1:])]
    assert torch.equal(torch.cat(chunks, dim=-1), expected)


# ---- training -------------------------------------------------------------------------


def _two_class_data(gen, n, n_in=8, steps=40):
    """Class 0: the first half of the inputs fire at 0.4 per step, the rest at 0.05; class
    1 the other way round."""
    labels = torch.randint(0, 2, (n,), generator=gen)
    first_half = torch.arange(n_in) < n_in // 2
    hot = first_half[None, :] == (labels[:, None] == 0)
    rate = 0.05 + 0.35 * hot.float()
    x = (torch.rand(n, n_in, steps, generator=gen) < rate[..., None]).float()
    return x, labels


def test_learns_a_separable_two_class_problem():
    gen = torch.Generator().manual_seed(0)
    torch.manual_seed(0)
    x_train, y_train = _two_class_data(gen, 64)
    x_test, y_test = _two_class_data(gen, 64)
    net = SpikingClassifier(8, 2, hidden=(16,))
    optimizer = torch.optim.Adam(net.parameters(), lr=0.01)
    loss_fn = SpikeRate()  # the paper's rates
    with torch.no_grad():
        first = loss_fn(net(x_test), y_test).item()
    for _ in range(200):
        idx = torch.randint(0, 64, (16,), generator=gen)
        loss = loss_fn(net(x_train[idx]), y_train[idx])
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        assert (net.predict(x_test) == y_test).float().mean() >= 0.95
        assert loss_fn(net(x_test), y_test).item() < 0.25 * first
