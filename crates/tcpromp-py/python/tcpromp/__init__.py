"""tcpromp: task-constrained probabilistic movement primitives (a Rust library) from Python.

Arrays are numpy float64, rows are time: (steps, joints) or (steps, 3). Bad input raises
ValueError (file errors OSError) with the library's message; a task without a solution raises
tcpromp.NoSolution. See crates/tcpromp-py/README.md.
"""

from ._tcpromp import (
    CheckReport,
    JointTrajectory,
    NoSolution,
    OptimizeReport,
    ProMP,
    Robot,
    Scene,
    ToolTrajectory,
    __version__,
    adapt,
    check,
    fk,
    generalize,
    ik,
    ik_path,
    load_demo,
    optimize,
)

__all__ = [
    "CheckReport",
    "JointTrajectory",
    "NoSolution",
    "OptimizeReport",
    "ProMP",
    "Robot",
    "Scene",
    "ToolTrajectory",
    "__version__",
    "adapt",
    "check",
    "fk",
    "generalize",
    "ik",
    "ik_path",
    "load_demo",
    "optimize",
]
