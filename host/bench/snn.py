"""SNN training benchmark: one training step (forward, spike-rate loss, backward) of the
paper's network (inputs -> 128 -> 256 -> 512 -> 64 -> 14 CUBA-LIF blocks) on random input
spikes, in sample-steps per second (batch x time steps / seconds), for

    fused      this package's network with the C neuron kernel (csrc/cuba.c), its first
               block as the recipe trains it (input gains, the inputs centred: a bias per
               neuron, synapse.py)
    lava-dl    the same in lava-dl's arithmetic (--lava-dl: integer neurons in C, 8-bit
               weights)
    torch      the same float network with the neuron recurrence as a plain torch loop
    snntorch   snnTorch: nn.Linear + snn.Synaptic per layer, stepped in Python, the usual way
               to write it (the first Linear with a bias, as the NIR export's Affine gives
               the centred first block to snnTorch's importer); Synaptic with alpha =
               1 - current decay, beta = 1 - voltage decay, the threshold, reset to zero
               without delay matches the CUBA-LIF neuron (its graph has no inter-layer
               delay, which costs nothing)

measured side by side in one run: the four alternate, each repeat of each timed once, and
the medians are compared. The figure is what training costs: the dense synapses' matrix
products are included and dominate the fused kernel's time.
"""

import statistics
import time

NAME = "snn"
HELP = "SNN training throughput: fused C kernel vs torch loop vs snnTorch"

HIDDEN = (128, 256, 512, 64)


def add_arguments(parser):
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--steps", type=int, default=1000, help="time steps per sample (1000)")
    parser.add_argument("--inputs", type=int, default=100)
    parser.add_argument("--classes", type=int, default=14)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--rate", type=float, default=0.05, help="input spike probability")
    parser.add_argument("--seed", type=int, default=2026)


def _snntorch_network(n_inputs, n_classes):
    import torch

    from ..snn import PAPER

    try:
        import snntorch
    except ImportError:
        return None
    sizes = [n_inputs, *HIDDEN, n_classes]
    linears = torch.nn.ModuleList(
        torch.nn.Linear(a, b, bias=k == 0) for k, (a, b) in enumerate(zip(sizes[:-1], sizes[1:]))
    )
    neurons = torch.nn.ModuleList(
        snntorch.Synaptic(
            alpha=1 - PAPER.current_decay,
            beta=1 - PAPER.voltage_decay,
            threshold=PAPER.threshold,
            reset_mechanism="zero",
            reset_delay=False,
        )  # fmt: skip
        for _ in linears
    )

    def forward(x):
        """x (batch, inputs, time) -> output spikes (batch, classes, time)."""
        states = [n.init_synaptic() for n in neurons]
        out = []
        for x_t in x.permute(2, 0, 1):
            h = x_t
            for k, (linear, neuron) in enumerate(zip(linears, neurons)):
                h, syn, mem = neuron(linear(h), *states[k])
                states[k] = (syn, mem)
            out.append(h)
        return torch.stack(out, dim=-1)

    forward.parameters = linears.parameters
    return forward


def _step(forward, parameters, x, y, loss):
    for p in parameters():
        p.grad = None
    t0 = time.perf_counter()
    loss(forward(x), y).backward()
    return time.perf_counter() - t0


def run(args):
    import torch  # here: `neurohand bench` and its other benchmarks start without it

    from ..snn import SpikeRate, SpikingClassifier

    for name in ("batch", "steps", "inputs", "classes", "repeats"):
        if getattr(args, name) < 1:
            raise ValueError("--%s must be >= 1" % name)
    torch.manual_seed(args.seed)
    x = (torch.rand(args.batch, args.inputs, args.steps) < args.rate).float()
    y = torch.randint(0, args.classes, (args.batch,))
    loss = SpikeRate()
    candidates = {}
    for backend in ("c", "torch"):
        net = SpikingClassifier(args.inputs, args.classes, HIDDEN, backend=backend,
                                input_gain=True, input_centre=True)  # fmt: skip
        net.set_input_centre(x.mean(dim=(0, 2)))  # the gains stay 1: the cost is the same
        candidates["fused" if backend == "c" else "torch"] = (net, net.parameters)
    lava = SpikingClassifier(args.inputs, args.classes, HIDDEN, quantize_weights=True,
                             fixed_point=True, backend="c")  # fmt: skip
    candidates["lava-dl"] = (lava, lava.parameters)
    snntorch_net = _snntorch_network(args.inputs, args.classes)
    if snntorch_net is not None:
        candidates["snntorch"] = (snntorch_net, snntorch_net.parameters)
    times = {name: [] for name in candidates}
    for repeat in range(args.repeats + 1):  # the first round warms up and is not counted
        for name, (forward, parameters) in candidates.items():
            seconds = _step(forward, parameters, x, y, loss)
            if repeat:
                times[name].append(seconds)
    rate = {name: args.batch * args.steps / statistics.median(t) for name, t in times.items()}
    result = {
        "batch": args.batch, "steps": args.steps, "inputs": args.inputs,
        "hidden": list(HIDDEN), "classes": args.classes, "threads": torch.get_num_threads(),
        "fused_sample_steps_per_s": round(rate["fused"]),
        "lava_dl_sample_steps_per_s": round(rate["lava-dl"]),
        "torch_loop_sample_steps_per_s": round(rate["torch"]),
        "snntorch_sample_steps_per_s": round(rate["snntorch"]) if "snntorch" in rate else None,
        "speedup_vs_torch_loop": round(rate["fused"] / rate["torch"], 2),
        "lava_dl_cost_vs_fused": round(rate["fused"] / rate["lava-dl"], 2),
        "speedup_vs_snntorch": round(rate["fused"] / rate["snntorch"], 2)
        if "snntorch" in rate else None,
    }  # fmt: skip
    if "snntorch" not in rate:
        result["note"] = "snntorch is not installed (pip install snntorch): no comparison"
    return result
