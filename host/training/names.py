"""The names a command line offers before torch is loaded (`neurohand bench --help` needs them
and no network): the model kinds (networks.py), the tasks and the default bin width
(data.py)."""

MODEL_KINDS = ("snn", "lstm", "transformer")
TASKS = {"object": "object", "object-pose": "object_pose"}
DEFAULT_BIN_MS = 40.0  # the SNN's time step on a dataset folder (the paper's network)
