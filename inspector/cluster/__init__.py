"""Whole-dataset work on Ray: ``--ray [ADDRESS]`` on ``synth-dataset``, ``label``, ``score``
and ``eval``.

Ray is optional (the ``cluster`` extra). Work is split per recording (and per chunk of frames
for inference); model inference runs in actor pools that load the checkpoint once per actor;
every file is written by the same code the local command uses, and the review database by the
driver alone. Modules: ``runtime`` (joining or starting Ray, ``--ray``), ``progress`` (one
``inspector.progress.Progress`` fed by the workers), ``synth``, ``label``, ``score`` (with a
checkpoint), ``evidence`` (``score --pred`` / ``--no-model``: no network) and ``evaluate``
(each command's runner).
Importing this package does not import Ray.
"""

from __future__ import annotations

from .runtime import RayAddress as RayAddress
from .runtime import add_ray_argument as add_ray_argument
from .runtime import ray_session as ray_session
from .runtime import require_ray as require_ray
