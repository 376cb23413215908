"""Export of a SpikingClassifier to NIR (the Neuromorphic Intermediate Representation, package
`nir`), for other simulators and neuromorphic hardware.

Each block becomes a nir.Linear (its synapse's weights as the forward uses them, quantised
when 8-bit weights are on; a nir.Affine, with the bias -W m, for a first block that centres
its inputs) followed by a nir.CubaLIF. NIR is continuous in time:

    tau_syn dI/dt = -I + w_in x            tau_mem dv/dt = (v_leak - v) + r I

and a simulator integrates it with a step dt of its choice. Its forward-Euler step is this
package's discrete neuron (cuba.py) exactly when

    tau_syn = dt / alpha_u     w_in = 1 / alpha_u     (I[t] = (1 - alpha_u) I[t-1] + x[t])
    tau_mem = dt / alpha_v     r = 1 / alpha_v        (v[t] = (1 - alpha_v) v[t-1] + I[t])
    v_leak = 0, v_reset = 0, v_threshold = theta

so the graph records the decays faithfully for any dt. The default dt = 1e-4 s is the step
snnTorch's NIR importer assumes (it maps tau back to alpha = 1 - dt / tau); pass the network's
real step (the bin width, in seconds) for physically meaningful time constants when the target
lets you set dt.

The one-step delay between blocks (network.py) is, by default, not in the graph: snnTorch
cannot import nir.Delay. Without it an imported network's output at step t is this network's
at step t + n_blocks (the graph's metadata says so). delays=True puts a nir.Delay of dt
after every neuron layer, the complete model, for targets that support it.

Both this package and snnTorch fire at v > threshold. Fixed-point (lava-dl integer) networks
export their floating-point weights and decays: a float simulator of the graph runs the float
mode, not the integer arithmetic.
"""

import numpy as np

try:
    import nir
except ImportError:  # an optional dependency: only export needs it
    nir = None

SNNTORCH_DT = 1e-4


def _require_nir():
    if nir is None:
        raise RuntimeError("NIR export needs the package `nir` (pip install nir)")


def _vector(value, n):
    return np.full(n, float(value), dtype=np.float32)


def to_nir(network, dt=SNNTORCH_DT, delays=False):
    """The nir.NIRGraph of a network.SpikingClassifier."""
    _require_nir()
    blocks = list(network.blocks)
    n_in = blocks[0].synapse.linear.in_features
    nodes = {"input": nir.Input(input_type={"input": np.array([n_in])})}
    edges, previous = [], "input"
    for k, block in enumerate(blocks):
        weight = block.synapse.weight.detach().cpu().numpy().astype(np.float32)
        n = weight.shape[0]
        alpha_u = float(block.neuron.alpha_u.detach().reshape(-1)[0])
        alpha_v = float(block.neuron.alpha_v.detach().reshape(-1)[0])
        bias = block.synapse.bias
        if bias is None:
            nodes["fc%d" % k] = nir.Linear(weight=weight)
        else:  # the first block of a network that centres its inputs (synapse.py)
            bias = bias.detach().cpu().numpy().astype(np.float32)
            nodes["fc%d" % k] = nir.Affine(weight=weight, bias=bias)
        nodes["lif%d" % k] = nir.CubaLIF(
            tau_syn=_vector(dt / alpha_u, n), tau_mem=_vector(dt / alpha_v, n),
            r=_vector(1.0 / alpha_v, n), v_leak=_vector(0.0, n),
            v_threshold=_vector(block.neuron.params.threshold, n), v_reset=_vector(0.0, n),
            w_in=_vector(1.0 / alpha_u, n),
        )  # fmt: skip
        edges += [(previous, "fc%d" % k), ("fc%d" % k, "lif%d" % k)]
        previous = "lif%d" % k
        if delays and block.delay:
            nodes["delay%d" % k] = nir.Delay(delay=_vector(dt, n))
            edges.append((previous, "delay%d" % k))
            previous = "delay%d" % k
    n_out = blocks[-1].synapse.linear.out_features
    nodes["output"] = nir.Output(output_type={"output": np.array([n_out])})
    edges.append((previous, "output"))
    metadata = {
        "source": "neurohand",
        "dt": dt,
        "delay_steps_per_block": 1,
        "delays_in_graph": bool(delays),
        "fires_at": "v > threshold",
    }
    return nir.NIRGraph(nodes=nodes, edges=edges, metadata=metadata)


def export_nir(network, path, dt=SNNTORCH_DT, delays=False):
    """Write the network's NIR graph to `path` (NIR's HDF5 file format)."""
    _require_nir()
    nir.write(path, to_nir(network, dt, delays))
