"""The layers of the package, lowest first: the one place that says which top-level package may import which.

A module of `cuvo.<a>` may import `cuvo.<b>` only when `b` is in a lower layer than `a` (or `a` itself).
Packages in the same layer do not import each other. `tests/test_layers.py` reads every module's imports
(those inside functions too) and fails on any other import, and on a top-level package missing here.
"""

LAYERS: tuple[tuple[str, ...], ...] = (
    ("_layers", "errors"),  # no cuvo imports
    ("allocator", "cpu_threads", "output_folder", "flow_viz", "schema"),  # utilities: malloc, threads, output folders, flow colours, configs
    ("geometry", "losses"),  # math on poses, frames and flow
    ("trajectory",),  # trajectories, alignment, metrics (evo's conventions)
    ("models",),  # the networks and their configs; they take state dicts, never files
    ("weights", "export"),  # reading/writing weight files and checkpoints; model export
    ("data",),  # dataset adapters
    ("synthetic",),  # the synthetic world: renderer, flow sampler, sequence writer
    ("augment",),  # analogy augmentation on data samples
    ("vo",),  # running a model over a sequence
    ("report",),  # tables, figures, profiles
    ("viz", "train"),  # the live viewer; training
    ("service",),  # the run service: one input -> runner -> run.json and the after-run steps
    ("experiments", "api"),  # the paper's experiments; the `cuvo.VO` library API
    ("cli",),  # the command line
    ("__main__",),  # `python -m cuvo`
)
"""Top-level packages and modules of `cuvo`, by layer, lowest first."""

ROOT_NAMES = ("__version__",)
"""Names any module may import from the root `cuvo` package (it defines them without importing anything)."""
