"""The examples at the end of each command's ``--help``: real commands, run from the repository's
root (``docs/results/models`` are the reference run's checkpoints, shipped with it; ``lfp/data/tasks/`` the
task files). ``tests/lfp/app/test_cli_behaviour.py`` parses every one with the real parser."""

from __future__ import annotations

__all__ = ["EXAMPLES", "epilog"]

EXAMPLES: dict[str, tuple[tuple[str, str], ...]] = {
    "collect": (
        ("every demonstration and primitive run of the paper's two tasks, in the sim (resumable)",
         "lfp collect --out data"),
        ("one task file's demonstrations only",
         "lfp collect --out data --task lfp/data/tasks/centre.toml --kind demonstration"),
        ("each episode in a random room of its own", "lfp collect --out data-rooms --randomise-rooms --room-seed 3"),
    ),
    "train": (
        ("the experts of both tasks and the four action predictors", "lfp train --data data --out models"),
        ("a short run of one expert", "lfp train --data data --out models --predictors pushpull --epochs 20"),
    ),
    "evaluate": (
        ("the shipped reference models on a few starts of one task, single-image mode",
         "lfp evaluate --models docs/results/models --out eval --task pushpull --mode single --sample 6"),
        ("through a bridge (lfp bridge --backend sim in another terminal)",
         "lfp evaluate --models docs/results/models --out eval --driver zenoh://127.0.0.1:7447/baxter"),
        ("a fleet of two simulated robots, recorded metric: the paper's",
         "lfp evaluate --models docs/results/models --out eval --driver sim --driver sim --metric mse"),
        ("on Ray: sim actors of the cluster RAY_ADDRESS names, else of a one-node instance (docs/cluster.md)",
         "lfp evaluate --models docs/results/models --out eval --task movetopos --executor ray"),
    ),
    "reproduce": (
        ("a smoke run of a few minutes", "lfp reproduce --out results-quick --quick"),
        ("the paper's experiment (about 20 minutes on 2 cores; rerun to resume)", "lfp reproduce --out results"),
        ("on a task file of your own", "lfp reproduce --out results-centre --task lfp/data/tasks/centre.toml"),
        ("each training and evaluation a task of the Ray cluster RAY_ADDRESS names, else of a one-node instance "
         "(docs/cluster.md)", "lfp reproduce --out results --executor ray --jobs 8"),
    ),
    "calibrate": (
        ("the sim's camera", "lfp calibrate --out cal"),
        ("a robot's camera through its bridge", "lfp calibrate --out cal --driver zenoh://127.0.0.1:7447/baxter"),
    ),
    "robustness": (
        ("two scene changes on a few starts", "lfp robustness --models docs/results/models --out rob "
                                               "--perturb light-dim camera-moved --sample 4"),
        ("a task file, one mode, a combination",
         "lfp robustness --models docs/results/models --out rob-centre --task lfp/data/tasks/centre.toml "
         "--mode single --perturb light=0.6,noise=8"),
        ("the severity sweeps", "lfp robustness --models docs/results/models --out rob-sweeps --sweep"),
        ("the severity sweeps on Ray (the cluster RAY_ADDRESS names, else a one-node instance)",
         "lfp robustness --models docs/results/models --out rob-sweeps --sweep --executor ray"),
    ),
    "bridge": (
        ("the simulation over Zenoh on loopback", "lfp bridge --backend sim --port 7447"),
        ("a Baxter over ROS 1 (ROS_MASTER_URI)", "lfp bridge --backend baxter --robot-id baxter-a"),
    ),
    "bridge-check": (
        ("every check, the results also as JSON", "lfp bridge-check zenoh://127.0.0.1:7447/baxter --json check.json"),
        ("without moving the arm", "lfp bridge-check zenoh://127.0.0.1:7447/baxter --no-motion"),
    ),
    "baxter-sim": (
        ("the simulation as a Baxter on the ROS master ROS_MASTER_URI names", "lfp baxter-sim"),
    ),
    "view": (
        ("open a recording (made with --record FILE.rrd)", "lfp view eval.rrd"),
        ("what it holds, on a machine without a display", "lfp view eval.rrd --summary"),
        ("serve it to a browser from a headless machine (then ssh -L 9090:localhost:9090 -L 9876:localhost:9876)",
         "lfp view eval.rrd --web --web-port 9090 --grpc-port 9876"),
    ),
}


def epilog(command: str) -> str | None:
    """The ``examples:`` block of ``command``'s help, or None where it has none."""
    examples = EXAMPLES.get(command)
    if not examples:
        return None
    return "examples:\n" + "\n".join(f"  # {what}\n  {line}" for what, line in examples)
