"""The live 3D browser view (viser, the ``viewer`` extra), the person's hand, and replays.

The view runs in its own process (:class:`ViewerProcess`); the control loop publishes snapshots
to it through shared memory (:class:`SnapshotChannel`, seqlocked) via :class:`LoopLink`, the
``observer`` of :func:`~cablehaptics.runtime.run_loop`, and reads the hand's target and the
operator's requests back. See ``docs/viewer.md``.

Importing this package does not import viser (the viewer process does).
"""

from .link import DEFAULT_EVERY, LoopLink, TunableController, retuned_scene
from .live import attach_view, live_session, run_live
from .live_hand import LiveTarget, live_hand
from .process import LOOPBACK, ViewerProcess, check_viewer_installed
from .snapshot import CONTROL_FIELDS, EXTRA_FIELDS, FEEDFORWARD_MODES, SnapshotChannel

__all__ = [
    "CONTROL_FIELDS",
    "DEFAULT_EVERY",
    "EXTRA_FIELDS",
    "FEEDFORWARD_MODES",
    "LOOPBACK",
    "LiveTarget",
    "LoopLink",
    "SnapshotChannel",
    "TunableController",
    "ViewerProcess",
    "attach_view",
    "check_viewer_installed",
    "live_hand",
    "live_session",
    "retuned_scene",
    "run_live",
]
