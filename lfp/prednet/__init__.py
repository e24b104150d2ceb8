"""PredNet (Lotter, Kreiman & Cox 2016) in PyTorch: the hardware-independent learning core.

It imports only torch, numpy, safetensors and the standard library (:mod:`lfp_baxter.core.atomic_files` is
standard library only), and never hard-codes a device (everything defaults to the CPU).

* :mod:`lfp_baxter.lfp.prednet.config` - the architecture and resolution (:class:`PredNetConfig`).
* :mod:`lfp_baxter.lfp.prednet.model` - the network and the forward pass training runs (:class:`PredNet`).
* :mod:`lfp_baxter.lfp.prednet.kernels` - the building blocks of the inference passes below.
* :mod:`lfp_baxter.lfp.prednet.readout` - n networks' single-image predictions in one grouped pass
  (:class:`SingleImageReadout`).
* :mod:`lfp_baxter.lfp.prednet.stateful` - the predictor the policy steps frame by frame
  (:class:`StatefulPredictor`).
* :mod:`lfp_baxter.lfp.prednet.parallel` - two inference passes on two threads (:func:`run_concurrently`).
* :mod:`lfp_baxter.lfp.prednet.checkpoints` - safetensors checkpoints with a checked JSON sidecar.

Training runs :meth:`PredNet.forward`; the inference passes are rearrangements of it built from
the trained weights, equal to it up to float rounding. The training losses are training's
(:mod:`lfp_baxter.lfp.training.predictor`).
"""

from lfp_baxter.lfp.prednet.checkpoints import (
    CHECKPOINT_FORMAT_VERSION,
    CheckpointError,
    load_checkpoint,
    read_sidecar,
    save_checkpoint,
    sidecar_path,
)
from lfp_baxter.lfp.prednet.config import COORDINATE_CHANNELS, KITTI_STACK_SIZES, NORMALISATION, PredNetConfig
from lfp_baxter.lfp.prednet.model import GATES, PredNet, PredNetState, coordinate_maps, hard_sigmoid, images_to_frames
from lfp_baxter.lfp.prednet.parallel import run_concurrently
from lfp_baxter.lfp.prednet.readout import SingleImageReadout, share_one_readout
from lfp_baxter.lfp.prednet.stateful import StatefulPredictor

__all__ = [
    "CHECKPOINT_FORMAT_VERSION",
    "COORDINATE_CHANNELS",
    "GATES",
    "KITTI_STACK_SIZES",
    "NORMALISATION",
    "CheckpointError",
    "PredNet",
    "PredNetConfig",
    "PredNetState",
    "SingleImageReadout",
    "StatefulPredictor",
    "coordinate_maps",
    "hard_sigmoid",
    "images_to_frames",
    "load_checkpoint",
    "read_sidecar",
    "run_concurrently",
    "save_checkpoint",
    "share_one_readout",
    "sidecar_path",
]
